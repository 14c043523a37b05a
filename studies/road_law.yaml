# Issue 21 item 4: one design of the proposed law's variant for both roads, tuned through the
# `typical` implementation (the sampled loop inside the NLP, robust over body mass -20%, 0, +20%):
# the paper's bump (time domain: travel 8 cm, force 2.5 kN, tire contact) and ISO 8608 class C at
# 20 m/s judged by its exact stationary metrics (travel RMS at most the passive car's 13.28 mm,
# tire-load RMS at most 1.6x passive's 1012 N). Each scenario's objective is normalised by the
# passive car on it and weighted by 1/goal (bump acc RMS 0.5x, ISO Wk 0.75x), and the tuning
# minimises the worst over scenarios x cars: below 1 everywhere means the goal's ride figures are
# met. The variant is dobc-reference-leaky (its reference's y1 through the practical sensors'
# leaky reconstruction, docs/road-law.md), at the time scale omega = 36.4 rad/s; `tune.initial` is
# the best point of a Nelder-Mead search through the same figures, a start beside the defaults.
# Its tuned design is the shipped configs/designs/road_law.yaml (the start from the defaults wins).
# Measured: `/usr/bin/time -v dobtune run studies/road_law.yaml --jobs 2`, 2 min 0 s wall, 93 s CPU
# (load 4: other work on the 2 cores).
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
      initial: {c1: 0.514367781631375, c2: 0.5123754591721154, c3: 18.256831371576684, c4: 1.0000848427935431, lambda1: 128.37281492231918, lambda2: 130.58078859871966, eps1: 1000.0, eps2: 1000.0, k_ref: 13617.049451369005, c_ref: 1051.3916697671152, c_sky_ref: 3429.261481563099, c_gnd_ref: 560.5858047282211, leak_ref: 1.0}
objective: {acc_rms: 1.0}
limits: {travel: 0.08, force: 2500, tire_contact: true, tire_load_rms: 1619.0, travel_rms: 0.013277}
solver: {starts: 0, seed: 0, max_iter: 50, max_seconds: 2400}
