# Issue 21 item 4: one design of the proposed law's variant (dobc-reference) for both roads,
# tuned through the `typical` implementation (the sampled loop inside the NLP, robust over body
# mass -20%, 0, +20%): the paper's bump (time domain: travel 8 cm, force 2.5 kN, tire contact)
# and ISO 8608 class C at 20 m/s judged by its exact stationary metrics (travel RMS at most the
# passive car's 13.28 mm, tire-load RMS at most 1.6x passive's 1012 N). Each scenario's objective
# is normalised by the passive car on it and weighted by 1/goal (bump acc RMS 0.5x, ISO Wk
# 0.75x), and the tuning minimises the worst over scenarios x cars: below 1 everywhere means the
# goal's ride figures are met. `tune.initial` names the shipped configs/designs/road_law.yaml
# (found by a search through the same figures, docs/road-law.md) as a start beside the defaults.
name: road_law
description: >
  dobc-reference tuned through typical on the bump and on ISO C (stationary) together, over body
  mass -20/0/+20%: the design for both roads of issue 21.
vehicle: configs/vehicles/paper.yaml
implementation: typical
scenarios:
  - name: bump
    objective: {acc_rms: 2.0}
  - name: iso-C
    road: {type: iso8608, road_class: C, speed: 20.0}
    stationary: true
    objective: {acc_wk_rms: 1.3333333333}
controllers:
  - {name: passive, type: passive}
  - name: dobc-reference
    type: dobc-reference
    coordinates: scaled
    tune:
      aggregate: max
      initial: {c1: 2.087578442504171, c2: 0.4988398899657347, c3: 179.95086954312114,
                c4: 0.49581435287836795, lambda1: 67.02924896512742, lambda2: 52.604821591374616,
                eps1: 20.999351927613557, eps2: 21.87208942233111, k_ref: 15235.070339164935,
                c_ref: 1090.6145484535184, c_sky_ref: 2549.677662815458, c_gnd_ref: 532.7238979772533}
objective: {acc_rms: 1.0}
limits: {travel: 0.08, force: 2500, tire_contact: true, tire_load_rms: 1619.0, travel_rms: 0.013277}
solver: {starts: 0, seed: 0, max_iter: 50, max_seconds: 2400}
