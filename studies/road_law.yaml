# Issue 21 item 4: one design of the proposed law's variant for both roads, tuned through the
# `typical` implementation (the sampled loop inside the NLP, robust over body mass -20%, 0, +20%):
# the paper's bump (time domain: travel 8 cm, force 2.5 kN, tire contact) and ISO 8608 class C at
# 20 m/s judged by its exact stationary metrics (travel RMS at most the passive car's 13.28 mm,
# tire-load RMS at most 1.6x passive's 1012 N). Each scenario's objective is normalised by the
# passive car on it and weighted by 1/goal (bump acc RMS 0.5x, ISO Wk 0.75x), and the tuning
# minimises the worst over scenarios x cars: below 1 everywhere means the goal's ride figures are
# met. The variant is dobc-reference-leaky (its reference's y1 through the practical sensors'
# leaky reconstruction, docs/road-law.md), at the time scale omega = 36.4 rad/s; `tune.initial` is
# an earlier result of this study (before the merges of Dec 24 2026 moved IPOPT's paths), a start
# beside the family's defaults. Its tuned design is the shipped configs/designs/road_law.yaml.
# Measured: `/usr/bin/time -v dobtune run studies/road_law.yaml --jobs 2` on 2 idle cores,
# 1 min 13 s wall, 76 s CPU: optimal, worst goal-normalised ratio 0.9153.
name: road_law
description: >
  dobc-reference-leaky tuned through typical on the bump and on ISO C (stationary) together, over
  body mass -20/0/+20%: the design for both roads of issue 21 (configs/designs/road_law.yaml).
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
  - name: dobc-reference-leaky
    type: dobc-reference-leaky
    coordinates: scaled
    omega: 36.40369170204039
    tune:
      aggregate: max
      initial: {c1: 0.939697622083987, c2: 0.5000000249342009, c3: 2.0348822418422814,
                c4: 25.26364936292381, lambda1: 15.507061260904262, lambda2: 13.385940010745058,
                eps1: 999.9925601770607, eps2: 328.3283481867937, k_ref: 1465.6097758405099,
                c_ref: 1259.9268793790034, c_sky_ref: 437.762631706382, c_gnd_ref: 118.03900138431166,
                leak_ref: 0.7030372044957421}
objective: {acc_rms: 1.0}
limits: {travel: 0.08, force: 2500, tire_contact: true, tire_load_rms: 1619.0, travel_rms: 0.013277}
solver: {starts: 0, seed: 0, max_iter: 50, max_seconds: 2400}
