# Benchmark (issue 11): the proposed law against the conventional one and the passive car, each
# tuned under the same limits on the paper's bump and on an ISO 8608 class C road at 20 m/s,
# with and without the road-holding limit (limits.tire_load: |dynamic tire load| <= static load),
# beside the physical limit (analysis.bound: the least body-acceleration RMS any force history
# achieves within the same limits, knowing the road; on the random road that of its seeded
# realisation). dobc-bump is tuned on the bump only and evaluated on both roads (the robust
# table): the bump-tuned law on a random road. The report's response_<scenario> figures give
# every design's transmissibility (log-log, passive beside, wheel hop marked).
# Kept short to run in minutes on 2 cores: 2 s horizons (one for both: dobc-bump is evaluated
# on both), 2 ms grid, a random road of 30 sinusoids up to
# 1.2 cycles/m (24 Hz at 20 m/s), one space-filling start besides the paper's gains.
name: benchmark
description: >
  Passive, backstepping and the proposed law tuned under the same travel and force limits, with
  and without the tire-load limit, on the bump and on an ISO 8608 class C road at 20 m/s, beside
  the physical limit and in the frequency domain.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 2.0
    dt: 0.002
  - name: iso-C
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 30, n_max: 1.2}
    t_end: 2.0
    dt: 0.002
controllers:
  - name: passive
    type: passive
  - name: backstepping
    type: backstepping
    coordinates: physical
    tune: {}
  - name: dobc
    type: dobc
    coordinates: scaled
    tune: {}
  - name: dobc-bump
    type: dobc
    coordinates: scaled
    tune: {aggregate: mean, scenarios: [bump]}
objective: {acc_rms: 1.0}
comfort_weighting: true
limits: {travel: 0.08, force: 2500}
solver: {starts: 1, seed: 0, max_iter: 40, reltol: 1.0e-6, abstol: 1.0e-8}
sweep:
  grid:
    limits.tire_load: [false, true]
analysis:
  bound: true
  bound_random_roads: true
  response: true
outputs:
  figures: [responses]
