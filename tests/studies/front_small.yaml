# A small comfort / road-holding front (tests/report/test_front_figure.py): two families tuned on
# the ideal loop on ISO 8608 class C at 20 m/s (stationary), travel RMS at most the passive car's,
# the tire-load RMS limit swept over two values; the passive car beside. Few iterations, a short
# realisation for the peaks: the run takes seconds.
name: front_small
vehicle: {name: paper, body_mass: 290.0, wheel_mass: 59.0, spring_stiffness: 16812.0,
          tire_stiffness: 190000.0, damping: 1000.0}
scenarios:
  - name: iso-C
    road: {type: iso8608, road_class: C, speed: 20.0, seed: 2, components: 10}
    t_end: 0.5
    dt: 0.01
controllers:
  - {name: passive, type: passive}
  - {name: sky, type: skyhook, tune: {}}
  - {name: skygnd, type: skyhook-groundhook, tune: {}}
objective: {acc_wk_rms: 1.0}
limits: {travel: 0.08, force: 2500, stationary: true, travel_rms: 0.013277}
solver: {starts: 0, max_iter: 20}
outputs: {tables: [csv, json, markdown, latex], figures: [front]}
sweep:
  grid:
    limits.tire_load_rms: [950.0, 1300.0]
