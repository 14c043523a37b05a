# The benchmark on a car (issue 20 item 6): every family of studies/benchmark.yaml tuned through
# the `typical` implementation (1 kHz, one sample of delay, 30 Hz actuator with the observer fed
# the commanded force, 2.5 kN saturation, the practical sensors with their noise and leaky
# integrators), robust over body mass -20/0/+20 %, with the benchmark's travel and force limits,
# tire contact and the sweep over the dynamic tire-load RMS limit (none, 400 N: the passive
# car's road holding on the bump).
#
# The decay rate is 0.3 1/s, not the benchmark's 3 1/s. Through `typical` the sensors' leaky
# integrators (corner 1 rad/s) and the observer bound the decay rate the sampled loop can
# certify: about 1.8 1/s for skyhook, 1.4-1.65 for LQR, and 0.33-0.38 1/s for the proposed law
# (phase one from the three starts of this study, which minimises the worst certificate alone).
# With 3 1/s every family is infeasible, which compares nothing; with 0.4 1/s the proposed law
# is (measured). 0.3 1/s is below every family's reachable rate, so the rate excludes no family by
# itself and still rules out designs that hold the body with a pole near the origin
# (docs/benchmark.md, "The benchmark on a car").
#
# Kept short to run within 10 minutes on 2 cores: 2 s horizon, 5 ms output grid, the default
# start and two space-filling ones (solver.starts: 2; with its default start alone, the proposed
# law ended infeasible at 0.4 1/s), 60 IPOPT iterations a trust-region round (at most 4 x 60 over
# the rounds of a start). The same settings hold on both roads (solver settings are the study's,
# not a scenario's). Measured with both roads (`/usr/bin/time -v dobtune run
# studies/benchmark_typical.yaml --jobs 2`, OPENBLAS_NUM_THREADS=1, 2 shared cores at a load of
# 4.3-10): 721 s CPU, 22 min 33 s wall. On 2 cores with no other session (load 0.35 before, 1.2-2.2
# during: this run alone), the default environment, main at f28d3a8: 7 min 14 s wall, 768 s CPU,
# exit 0. One stationary dobc point alone (3 starts, --jobs 1): 35 s CPU with the
# numpy adjoint of the stationary metrics, 244 s before it. The ideal reference (`--set
# implementation=null --set solver.reltol=1e-8 --set solver.abstol=1e-10`; at 1e-6 the ideal
# re-simulation refuses designs): 599 s CPU. Results: docs/benchmark.md, "The benchmark on a car".
#
# The ISO 8608 class C road at 20 m/s is the second scenario, judged by its exact stationary
# metrics through `typical` (`scenarios[].stationary`: the sampled loop's RMS on the road's PSD,
# full ISO band, the sensor noise included; its own objective acc_wk_rms, the Wk-weighted body
# acceleration over the passive car's). Every tuned family gets one point per road (no
# `tune.aggregate`): the benchmark's families compared on each road, as studies/benchmark.yaml
# does ideally. On the stationary road the tire-load limit is the stationary tire-load RMS; the
# travel and force peaks and tire contact are imposed on the paper's bump (what the implementation
# simulates), the decay rate by the sampled loop's certificate. With 400 N every family is
# infeasible on the road (ideally too): 400 N is the bump's road-holding figure, the passive car
# has 1012 N there; studies/front_iso.yaml sweeps the road's own tire-load limits.
name: benchmark_typical
description: >
  Every controller family tuned through the typical implementation (sampled at 1 kHz, delayed,
  30 Hz actuator, practical noisy sensors; robust over body mass -20/0/+20 %) under the
  benchmark's travel and force limits and tire contact, a 0.3 1/s certified decay rate, without
  and with a 400 N tire-load RMS limit, on the paper's bump and on ISO 8608 class C at 20 m/s
  (stationary, Wk-weighted).
vehicle: configs/vehicles/paper.yaml
implementation: typical
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 2.0
    dt: 0.005
  - name: iso-C
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 30}
    t_end: 2.0
    dt: 0.005
    stationary: true
    objective: {acc_wk_rms: 1.0}
controllers:
  - {name: passive, type: passive}
  - {name: passive-tuned, type: passive, tune: {}}
  - {name: skyhook, type: skyhook, tune: {}}
  - {name: skyhook-groundhook, type: skyhook-groundhook, tune: {}}
  - {name: statefb, type: statefb, tune: {}}
  - {name: lqr, type: lqr, tune: {}}
  - {name: backstepping, type: backstepping, coordinates: physical, tune: {}}
  - {name: dobc, type: dobc, coordinates: scaled, tune: {}}
objective: {acc_rms: 1.0}
comfort_weighting: true
limits: {travel: 0.08, force: 2500, tire_contact: true, decay_rate: 0.3}
solver: {starts: 2, seed: 0, max_iter: 60, reltol: 1.0e-6, abstol: 1.0e-8}
sweep:
  grid:
    limits.tire_load_rms: [null, 400.0]
