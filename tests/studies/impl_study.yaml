# A passive car and a moderate fixed dobc, 1 s (tests/study/test_study_implementation.py,
# which adds its implementation: block at the end).
name: impl_study
scenarios:
  - {name: bump, t_end: 1.0}
controllers:
  - {name: passive, type: passive}
  - name: moderate
    type: dobc
    coordinates: scaled
    gains: {c: [10, 10, 10, 10], lambda: [200, 200], epsilon: [10, 10]}
