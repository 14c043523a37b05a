# The paper's tuning under the benchmark's requirements (studies/benchmark.yaml): the car, bump,
# horizon, objective and limits of paper_reproduction.yaml, plus what suspension engineers ask
# for: tire contact (the tire never lifts off), a closed-loop decay rate of 3 1/s (every pole's
# real part <= -3 1/s: the loop settles) and a dynamic tire-load RMS limit of 400 N (road
# holding no worse than the passive car's, about 316 N here, by more than a quarter). With the
# paper's limits alone the problem's limit is zero (the body can be held still while the wheel
# rides the bump undamped: DESIGN section 8); these requirements exclude that law, so the
# physical limit (analysis.bound) is a real reference and the tuned laws' ratio to it means
# something. `make demo` runs this study beside paper_reproduction.yaml.
name: paper_requirements
description: >
  The paper's experiment (the bump on the published car, 8 cm / 2.5 kN) with the benchmark's
  requirements added: tire contact, a 3 1/s decay rate and a 400 N tire-load RMS limit; passive
  and both laws tuned, beside the physical limit under the same limits.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 3.0
    dt: 0.001
controllers:
  - name: passive
    type: passive
  - name: backstepping-tuned
    type: backstepping
    coordinates: physical
    tune: {}
  - name: dobc-tuned
    type: dobc
    coordinates: scaled
    tune: {}
objective: {acc_rms: 1.0}
limits: {travel: 0.08, force: 2500, theorem: true, tire_contact: true, decay_rate: 3.0, tire_load_rms: 400.0}
solver: {starts: 2, seed: 0, max_iter: 50}
analysis: {bound: true}  # the physical limit under the same limits (its tire-load RMS limit active)
outputs:
  tables: [csv, markdown, latex, json]
  figures: [responses]
