# A small copy of studies/benchmark.yaml's requirements, for the tests that hold the report to
# reading what the run stored (tests/report/test_report.py): tire contact, a decay rate, a tire-load RMS
# limit and rest at the end on every design, a bump and a stationary (iso8608) road, fixed
# designs of three families and one tuned family, the transmissibility figure. Short horizon,
# coarse grid and one start of few iterations: the whole run takes a few seconds.
name: requirements_small
vehicle: {name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.2, duration: 0.25}
    t_end: 1.5
    dt: 0.01
  - name: rough
    road: {type: iso8608, road_class: C, speed: 20.0, components: 20}
    t_end: 1.5
    dt: 0.01
controllers:
  - {name: passive, type: passive}
  - {name: dobc-paper, type: dobc, coordinates: physical}
  - {name: sky, type: skyhook, gains: {c_sky: 2000.0}}
  - {name: sky-tuned, type: skyhook, tune: {}}
limits: {travel: 0.08, force: 2500, tire_contact: true, decay_rate: 1.0, tire_load_rms: 3000.0,
         rest_at_end: 0.5}
solver: {starts: 0, max_iter: 30}
analysis: {bound: false}
outputs: {tables: [csv, json, markdown], figures: [response]}
