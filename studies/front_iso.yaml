# IDEAL LOOP (issue 21 item 3, written against what main has): the comfort / road-holding front
# on the ISO 8608 class C road at 20 m/s, stationary (the exact RMS on the road's PSD, full ISO
# band). Issue 21 asks for every family tuned through the `typical` implementation; main tunes
# every family through an implementation on the bump, but not a stationary objective (the
# sampled loop's stationary metrics are not implemented), so every family here is tuned on the
# ideal loop (continuous, exact sensors) and this file must gain `implementation: typical` on
# each tuning when they are. Every tuned point also gets the
# causal limit at its tire-load limit (docs/causal.md). The sweep runs the tire-load RMS limit
# from 0.8x to 2x the passive car's stationary 1012 N; there is no stationary travel-RMS limit in
# main's tuning (issue 21 asks for travel RMS at most passive's), so travel is reported, not held.
# The bump's peak limits (8 cm, 2.5 kN) still apply on the simulated horizon.
name: front_iso
description: >
  Wk-weighted body acceleration against dynamic tire-load RMS on ISO 8608 class C at 20 m/s
  (stationary), every family tuned on the ideal loop under a swept tire-load RMS limit, beside
  the causal limit and the passive car.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: iso-C
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 30}
    t_end: 2.0
    dt: 0.005
controllers:
  - {name: passive, type: passive}
  - {name: skyhook-groundhook, type: skyhook-groundhook, tune: {}}
  - {name: statefb, type: statefb, tune: {}}
  - {name: lqr, type: lqr, tune: {}}
  - {name: dobc, type: dobc, coordinates: scaled, tune: {}}
  - {name: dobc-reference, type: dobc-reference, tune: {}}
objective: {acc_wk_rms: 1.0}
comfort_weighting: true
limits: {travel: 0.08, force: 2500, stationary: true}
solver: {starts: 1, seed: 0, max_iter: 100, reltol: 1.0e-6, abstol: 1.0e-8}
sweep:
  grid:
    limits.tire_load_rms: [810.0, 1012.0, 1315.0, 1646.0, 2024.0]
