# 9 points for the kill test: 3 masses x (passive, a fixed dobc, one cheap tuning)
# (tests/study/test_runner.py).
name: killme
scenarios:
  - name: bump
    t_end: 1.0
controllers:
  - {name: passive, type: passive}
  - name: dobc-scaled
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1.0, 1.0]}
  - {name: bt, type: backstepping, coordinates: physical, tune: {}}
solver: {starts: 0, max_iter: 5}
sweep:
  grid:
    vehicle.body_mass: [270.0, 290.0, 310.0]
