# The paper's experiment (section 4): the isolated bump on the published car, the published gains,
# and both controllers tuned under the same limits. `make demo` runs this study.
name: paper_reproduction
description: >
  Paper section 4 reproduced: passive, the conventional backstepping-like law (33) and the
  proposed law (23) with the published gains (the latter is refused: its gains reach 3e166),
  a computable proposed law in scaled coordinates, and both laws tuned under 8 cm / 2.5 kN.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 3.0
    dt: 0.001
controllers:
  - name: passive
    type: passive
  - name: backstepping-paper
    type: backstepping
    coordinates: physical
    gains: {c: [40, 40, 40, 40]}
  - name: dobc-paper
    type: dobc
    coordinates: physical
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [0.001, 0.001]}
  - name: dobc-scaled
    # the paper's c and lambda; eps = 1 is the largest round value inside lambda1/omega > 3*eps1
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1.0, 1.0]}
  - name: backstepping-tuned
    type: backstepping
    coordinates: physical
    tune: {}
  - name: dobc-tuned
    type: dobc
    coordinates: scaled
    tune: {}
objective: {acc_rms: 1.0}
limits: {travel: 0.08, force: 2500, theorem: true}
solver: {starts: 8, seed: 0, max_iter: 50}
outputs:
  tables: [csv, markdown, latex, json]
  figures: [responses, force, disturbance]
