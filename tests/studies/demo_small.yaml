# The demo's problem on a short horizon (tests/cli/test_demo.py): the limits placeholder holds the paper's
# or the benchmark's requirements.
name: $name
vehicle: $vehicle
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 1.0
    dt: 0.002
controllers:
  - {name: passive, type: passive}
  - {name: skyhook-tuned, type: skyhook, tune: {}}
objective: {acc_rms: 1.0}
limits: $limits
solver: {starts: 0, seed: 0, max_iter: 30}
outputs: {tables: [json], figures: []}
