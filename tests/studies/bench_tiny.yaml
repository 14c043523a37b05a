# Short horizon and a coarse grid: each bound (dt and dt/2) solves in well under a second
# (tests/report/test_benchmark_report.py, which adds its blocks at the extra placeholder).
name: bench_tiny
vehicle: {name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.2, duration: 0.25}
    t_end: 1.0
    dt: 0.01
  - name: rough
    road: {type: iso8608, road_class: C, speed: 20.0, components: 20}
    t_end: 1.0
    dt: 0.01
controllers:
  - {name: passive, type: passive}
  - {name: dobc-paper, type: dobc, coordinates: physical}
  - {name: sky, type: skyhook, gains: {c_sky: 2000.0}}
  - {name: bs_tuned, type: backstepping, coordinates: physical, tune: {}}
limits: {travel: 0.08, force: 2500, tire_load: true}
solver: {starts: 0, max_iter: 30}
$extra
