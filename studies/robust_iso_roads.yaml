# Robust tuning on random roads: ISO 8608 class B and C profiles at 20 m/s, body mass -20%, 0,
# +20% (232, 290, 348 kg), objective the ISO 2631-1 Wk-weighted body acceleration RMS.
# dobc-nominal is tuned on the nominal car on the class C road only; dobc-mean and dobc-worst
# over all six scenarios (mean and worst case). Every design is then evaluated on every scenario.
# The roads keep 40 sinusoids between 0.011 and 1.5 cycles/m (up to 30 Hz at 20 m/s) so that a
# tuning stays within minutes.
name: robust_iso_roads
description: >
  Nominal-tuned against robust-tuned (mean and worst case) proposed law on ISO 8608 class B and C
  roads at 20 m/s with body mass -20%/0/+20%, Wk-weighted comfort objective.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: B-light
    road: {type: iso8608, road_class: B, speed: 20.0, seed: 1, components: 40, n_max: 1.5}
    vehicle: {body_mass: 232.0}
    t_end: 3.0
    dt: 0.002
  - name: B-nominal
    road: {type: iso8608, road_class: B, speed: 20.0, seed: 1, components: 40, n_max: 1.5}
    t_end: 3.0
    dt: 0.002
  - name: B-heavy
    road: {type: iso8608, road_class: B, speed: 20.0, seed: 1, components: 40, n_max: 1.5}
    vehicle: {body_mass: 348.0}
    t_end: 3.0
    dt: 0.002
  - name: C-light
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 40, n_max: 1.5}
    vehicle: {body_mass: 232.0}
    t_end: 3.0
    dt: 0.002
  - name: C-nominal
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 40, n_max: 1.5}
    t_end: 3.0
    dt: 0.002
  - name: C-heavy
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 40, n_max: 1.5}
    vehicle: {body_mass: 348.0}
    t_end: 3.0
    dt: 0.002
controllers:
  - name: passive
    type: passive
  - name: dobc-nominal
    type: dobc
    coordinates: scaled
    tune: {aggregate: mean, scenarios: [C-nominal]}
  - name: dobc-mean
    type: dobc
    coordinates: scaled
    tune: {aggregate: mean}
  - name: dobc-worst
    type: dobc
    coordinates: scaled
    tune: {aggregate: max}
objective: {acc_wk_rms: 1.0}
limits: {travel: 0.08, force: 2500}
solver: {starts: 2, seed: 0, max_iter: 30, reltol: 1.0e-6, abstol: 1.0e-8}
outputs:
  figures: [responses, force]
