# Requirements as columns (tests/report/test_requirement_columns.py): fixed and tuned
# backstepping under a tire-load RMS limit (the limit placeholder) and tire contact.
name: reqcols
vehicle: $vehicle
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 1.0
    dt: 0.001
controllers:
  - {name: passive, type: passive}
  - name: backstepping-paper
    type: backstepping
    coordinates: physical
    gains: {c: [40, 40, 40, 40]}
  - name: backstepping-tuned
    type: backstepping
    coordinates: physical
    tune: {}
objective: {acc_rms: 1.0}
limits: {travel: 0.08, force: 2500, tire_load_rms: $limit, tire_contact: true}
solver: {starts: 0, seed: 0, max_iter: 60}
analysis: {bound: false}
outputs:
  tables: [json, markdown]
  figures: []
