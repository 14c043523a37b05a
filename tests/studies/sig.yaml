# 3 simulation points (about 0.3 s each), then one tuning (IPOPT, 14 iterations, about 1.5 s)
# (tests/study/test_signals.py).
name: sig
scenarios:
  - name: bump
    t_end: 3.0
controllers:
  - {name: passive, type: passive}
  - name: dobc-a
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1.0, 1.0]}
  - name: dobc-b
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [2.0, 2.0]}
  - {name: bt, type: backstepping, coordinates: physical, tune: {}}
solver: {starts: 0, max_iter: 40}
