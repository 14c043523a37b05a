# 4 fast fixed-gain points: 2 body masses x (passive, a computable dobc), 1 s horizon
# (tests/study/test_runner.py).
name: fast
scenarios:
  - name: bump
    t_end: 1.0
controllers:
  - {name: passive, type: passive}
  - name: dobc-scaled
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1.0, 1.0]}
sweep:
  grid:
    vehicle.body_mass: [270.0, 310.0]
