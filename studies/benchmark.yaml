# Benchmark (issue 11): the proposed law against what practitioners use, every family tuned under
# the same limits on the paper's bump and on an ISO 8608 class C road at 20 m/s, without and with
# a dynamic tire-load RMS limit of 500 N (about the passive car's 390 N on the bump and below its
# 870 N on this road sample), beside the physical limit (analysis.bound: the least
# body-acceleration RMS any force history achieves within the same limits knowing the road; on
# the random road that of its seeded realisation). dobc-bump is tuned on the bump only and
# evaluated on both roads (the robust table): the bump-tuned law on a random road. The report's
# stationary table gives every design's exact RMS values on the class C road's PSD, and the
# response_<scenario> figures its transmissibility (log-log, passive beside, wheel hop marked).
# The random road is tuned on its simulated sample: a stationary objective (limits.stationary)
# needs iso8608 roads on every scenario, so it would be a study of its own.
# Kept short to run in minutes on 2 cores: 2 s horizons (one for both, since dobc-bump is
# evaluated on both), a 5 ms grid, a road of 30 sinusoids up to 1.2 cycles/m (24 Hz at 20 m/s),
# the default start and one space-filling start per tuning.
name: benchmark
description: >
  Every controller family tuned under the same travel and force limits, without and with a
  tire-load RMS limit, on the bump and on an ISO 8608 class C road at 20 m/s, beside the physical
  limit, in stationary RMS on the random road and in the frequency domain.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 2.0
    dt: 0.005
  - name: iso-C
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 30, n_max: 1.2}
    t_end: 2.0
    dt: 0.005
controllers:
  - {name: passive, type: passive}
  - {name: passive-tuned, type: passive, tune: {}}
  - {name: skyhook, type: skyhook, tune: {}}
  - {name: skyhook-groundhook, type: skyhook-groundhook, tune: {}}
  - {name: statefb, type: statefb, tune: {}}
  - {name: lqr, type: lqr, tune: {}}
  - {name: backstepping, type: backstepping, coordinates: physical, tune: {}}
  - {name: dobc, type: dobc, coordinates: scaled, tune: {}}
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
    limits.tire_load_rms: [null, 500.0]
analysis:
  bound: true
  bound_random_roads: true
outputs:
  figures: [response]
