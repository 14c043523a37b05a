# The tiny study of the report tests (tests/report): passive, a computable scaled dobc, the
# refused published dobc, a tuned backstepping law, over a sweep of two travel limits.
name: tiny
vehicle: {name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 1.5
    dt: 0.002
controllers:
  - {name: passive, type: passive}
  - name: dobc-scaled
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1.0, 1.0]}
  - name: dobc-paper
    type: dobc
    coordinates: physical
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [0.001, 0.001]}
  - name: bs_tuned
    type: backstepping
    coordinates: physical
    tune: {}
limits: {travel: 0.08, force: 2500}
solver: {starts: 0, max_iter: 30}
sweep:
  grid:
    limits.travel: [0.07, 0.09]
