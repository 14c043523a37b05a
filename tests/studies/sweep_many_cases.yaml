# A sweep of more cases than one panel carries (8 body masses), for the tests of the overlaid
# figures (dobtune report --overlay): three fixed designs on a short bump, each re-simulated per
# case (the car changes, so does the passive car: it is a design of its own here). 0.6 s on a
# 20 ms grid: the whole run takes seconds.
name: sweep_many_cases
vehicle: {name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.1, duration: 0.25}
    t_end: 0.6
    dt: 0.02
controllers:
  - {name: passive, type: passive}
  - {name: skyhook, type: skyhook}
  - {name: lqr, type: lqr}
limits: {travel: 0.08, force: 2500}
sweep:
  grid:
    vehicle.body_mass: [250.0, 270.0, 290.0, 310.0, 330.0, 350.0, 370.0, 390.0]
analysis: {bound: false}
outputs: {tables: [json], figures: [responses]}
