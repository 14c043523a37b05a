# Robust tuning on random roads: ISO 8608 class B and C profiles at 20 m/s, body mass -20%, 0,
# +20% (232, 290, 348 kg), objective the ISO 2631-1 Wk-weighted body acceleration RMS.
# dobc-nominal is tuned on the nominal car on the class C road only; dobc-mean and dobc-worst
# over all six scenarios (mean and worst case), each also started from the C-nominal design
# (warm_start), so neither can end worse than it on its own aggregate. Every design is evaluated on every scenario;
# the per-scenario objective is acc_wk_rms divided by the passive car's on the same scenario.
# The roads keep 30 sinusoids between 0.011 and 1.2 cycles/m (up to 24 Hz at 20 m/s) and the
# horizon is 2 s, so that a robust tuning over six scenarios stays within minutes (about 1.5 min on
# 2 cores with 4 + 1 starts of 50 iterations; with 1 + 1 starts of 20 the nominal tuning stops in a
# worse local optimum).
# Limits as in the bump studies: 8 cm and 2.5 kN (the tuned designs peak at about 2.45 kN on the
# heavy car on the class C road; with the smaller budget of earlier versions the tuning could not
# find a design under 2.5 kN, and this study used 4 kN).
name: robust_iso_roads
description: >
  Nominal-tuned against robust-tuned (mean and worst case) proposed law on ISO 8608 class B and C
  roads at 20 m/s with body mass -20%/0/+20%, Wk-weighted comfort objective.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: B-light
    road: {type: iso8608, road_class: B, speed: 20.0, seed: 1, components: 30, n_max: 1.2}
    vehicle: {body_mass: 232.0}
    t_end: 2.0
    dt: 0.002
  - name: B-nominal
    road: {type: iso8608, road_class: B, speed: 20.0, seed: 1, components: 30, n_max: 1.2}
    t_end: 2.0
    dt: 0.002
  - name: B-heavy
    road: {type: iso8608, road_class: B, speed: 20.0, seed: 1, components: 30, n_max: 1.2}
    vehicle: {body_mass: 348.0}
    t_end: 2.0
    dt: 0.002
  - name: C-light
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 30, n_max: 1.2}
    vehicle: {body_mass: 232.0}
    t_end: 2.0
    dt: 0.002
  - name: C-nominal
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 30, n_max: 1.2}
    t_end: 2.0
    dt: 0.002
  - name: C-heavy
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 30, n_max: 1.2}
    vehicle: {body_mass: 348.0}
    t_end: 2.0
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
    tune: {aggregate: mean, warm_start: C-nominal}
  - name: dobc-worst
    type: dobc
    coordinates: scaled
    tune: {aggregate: max, warm_start: C-nominal}
objective: {acc_wk_rms: 1.0}
limits: {travel: 0.08, force: 2500}
# reltol 1e-7 (not 1e-6): at 1e-6 tuned designs are 1e-5 to 3e-5 off a tight solution, beyond
# the 1e-5 the independent check allows (docs/verification.md)
solver: {starts: 4, seed: 0, max_iter: 50, reltol: 1.0e-7, abstol: 1.0e-9}
outputs:
  figures: [responses, force]
