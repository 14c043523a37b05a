# THROUGH `typical` (issue 21 item 3): the comfort / road-holding front on the ISO 8608 class C
# road at 20 m/s, stationary (the sampled loop's exact RMS on the road's PSD, full ISO band, the
# sensor noise included), every family tuned through the `typical` implementation (robust over
# body mass -20%, 0, +20%) with the travel RMS at most the passive car's 13.28 mm
# (`limits.travel_rms`), under a swept tire-load RMS limit from 0.8x to 2x the passive car's
# stationary 1012 N. Every tuned point also gets the causal limit at its tire-load limit (and
# the passive car's travel; docs/causal.md). The bump's peak limits (8 cm, 2.5 kN) still apply
# on the simulated horizon. dobc-reference also starts from configs/designs/road_law_reference.yaml's
# gains, dobc-reference-leaky from an earlier result of studies/road_law.yaml (tune.initial).
# Measured (`/usr/bin/time -v dobtune run studies/front_iso.yaml --jobs 2`, Dec 24 2026): on 2
# idle cores 15 min 41 s wall, 1788 s CPU; on the shared machine (load 1.3-5) 23 min 05 s.
# Results: docs/road-law.md, "The front through `typical`".
name: front_iso
description: >
  Wk-weighted body acceleration against dynamic tire-load RMS on ISO 8608 class C at 20 m/s
  (stationary), every family tuned through typical with the travel RMS at most passive's under a swept tire-load RMS limit, beside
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
  - name: dobc-reference
    type: dobc-reference
    coordinates: scaled
    tune:
      initial: {c1: 2.087578442504171, c2: 0.4988398899657347, c3: 179.95086954312114,
                c4: 0.49581435287836795, lambda1: 67.02924896512742, lambda2: 52.604821591374616,
                eps1: 20.999351927613557, eps2: 21.87208942233111, k_ref: 15235.070339164935,
                c_ref: 1090.6145484535184, c_sky_ref: 2549.677662815458, c_gnd_ref: 532.7238979772533}
  - name: dobc-reference-leaky
    type: dobc-reference-leaky
    coordinates: scaled
    omega: 36.40369170204039
    tune:
      initial: {c1: 0.939697622083987, c2: 0.5000000249342009, c3: 2.0348822418422814,
                c4: 25.26364936292381, lambda1: 15.507061260904262, lambda2: 13.385940010745058,
                eps1: 999.9925601770607, eps2: 328.3283481867937, k_ref: 1465.6097758405099,
                c_ref: 1259.9268793790034, c_sky_ref: 437.762631706382, c_gnd_ref: 118.03900138431166,
                leak_ref: 0.7030372044957421}
objective: {acc_wk_rms: 1.0}
comfort_weighting: true
implementation: typical
limits: {travel: 0.08, force: 2500, stationary: true, travel_rms: 0.013277}
solver: {starts: 1, seed: 0, max_iter: 100, reltol: 1.0e-6, abstol: 1.0e-8}
sweep:
  grid:
    limits.tire_load_rms: [810.0, 1012.0, 1315.0, 1646.0, 2024.0]
