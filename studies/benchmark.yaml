# Benchmark (issue 11): the proposed law against what practitioners use. Every family is tuned
# under the same limits on the paper's bump and on an ISO 8608 class C road at 20 m/s: the travel
# and force limits, tire contact (the tire never lifts off) and a closed-loop decay rate of
# 3 1/s (every pole's real part <= -3 1/s: the loop settles, which excludes the degenerate
# designs that cancel the suspension force and leave the wheel undamped on the tire, or hold
# the body with a pole near the origin). The sweep adds a dynamic tire-load RMS limit: 400 N is
# about the passive car's 386 N on the bump ("road holding no worse than passive" there; no
# feedback design meets it on the random road, where the passive car has about 950 N), 900 N
# about the passive car's on the class C sample. Beside them the physical limit (analysis.bound:
# the least body-acceleration RMS any force history achieves within the same travel, force,
# tire-contact and tire-load limits knowing the road in advance; it has no decay rate, so it
# is a lower bound of every row; on the random road the bound of its seeded realisation).
# dobc-bump is tuned on the bump only and evaluated on both roads (the robust table): the
# bump-tuned law on a random road. The report's stationary table gives every design's exact
# RMS values on the class C road's PSD (the full ISO band, 0.011-2.83 cycles/m), and the
# response_<scenario> figures its transmissibility (log-log, passive beside, wheel hop marked).
# The random road is tuned on its simulated sample: a stationary objective (limits.stationary)
# needs iso8608 roads on every scenario, so it would be a study of its own.
# Kept short to run in minutes on 2 cores: 2 s horizons (one for both, since dobc-bump is
# evaluated on both), a 5 ms grid, a road of 30 sinusoids, the default start and one
# space-filling start per tuning, 100 IPOPT iterations each.
name: benchmark
description: >
  Every controller family tuned under the same travel and force limits, without and with a
  tire-load RMS limit, on the bump and on an ISO 8608 class C road at 20 m/s, beside the physical
  limit, in stationary RMS on the random road and in the frequency domain; tire contact and a
  3 1/s decay rate required of every tuned design.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 2.0
    dt: 0.005
  - name: iso-C
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 30}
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
limits: {travel: 0.08, force: 2500, tire_contact: true, decay_rate: 3.0}
# reltol 1e-7 (not 1e-6): at 1e-6 tuned designs are 1e-5 to 3e-5 off a tight solution, beyond
# the 1e-5 the independent check allows (docs/verification.md)
solver: {starts: 1, seed: 0, max_iter: 100, reltol: 1.0e-7, abstol: 1.0e-9}
sweep:
  grid:
    limits.tire_load_rms: [null, 400.0, 900.0]
analysis:
  bound: true
  bound_random_roads: true
outputs:
  figures: [response]
