# The shape of studies/benchmark.yaml's results at a fraction of its cost, for the tests of the
# report's layout (its LaTeX decision table, its figures' panels): every controller family, the
# benchmark's limits and requirements (travel, force, tire contact, a decay rate) and its sweep of
# a tire-load RMS limit, a bump and an ISO 8608 road, the comfort weighting. Each family is a
# fixed design at its default gains (a fixed point is shared by the three cases), and one family
# is tuned (one iteration: its statuses and notes, as a tuning's rows carry them). 0.6 s
# horizons on a 20 ms grid: the whole run takes seconds.
name: benchmark_shaped
vehicle: {name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.1, duration: 0.25}
    t_end: 0.6
    dt: 0.02
  - name: iso-C
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 10}
    t_end: 0.6
    dt: 0.02
controllers:
  - {name: passive, type: passive}
  - {name: skyhook, type: skyhook}
  - {name: skyhook-groundhook, type: skyhook-groundhook}
  - {name: statefb, type: statefb}
  - {name: lqr, type: lqr}
  - {name: backstepping, type: backstepping, coordinates: physical}
  - {name: dobc, type: dobc, coordinates: physical}
  - {name: dobc-reference, type: dobc-reference}
  - {name: dobc-reference-leaky, type: dobc-reference-leaky}
  - {name: dobc-bump, type: dobc, coordinates: scaled}
  - {name: skyhook-tuned, type: skyhook, tune: {}}
objective: {acc_rms: 1.0}
comfort_weighting: true
limits: {travel: 0.08, force: 2500, tire_contact: true, decay_rate: 3.0}
solver: {starts: 0, max_iter: 1}
sweep:
  grid:
    limits.tire_load_rms: [null, 400.0, 900.0]
analysis: {bound: false}
outputs: {tables: [json, markdown, latex], figures: []}
