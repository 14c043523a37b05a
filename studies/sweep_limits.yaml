# Both controllers tuned for every travel limit x force limit pair: what each limit costs.
name: sweep_limits
description: Tuning of both laws over travel limits 6, 8, 10 cm and force limits 1.5, 2.5, 3.5 kN.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
controllers:
  - name: backstepping-tuned
    type: backstepping
    coordinates: physical
    tune: {}
  - name: dobc-tuned
    type: dobc
    coordinates: scaled
    tune: {}
limits: {travel: 0.08, force: 2500}
solver: {starts: 4, seed: 0, max_iter: 50}
sweep:
  grid:
    limits.travel: [0.06, 0.08, 0.10]
    limits.force: [1500, 2500, 3500]
outputs:
  figures: [sweep, pareto, responses]
