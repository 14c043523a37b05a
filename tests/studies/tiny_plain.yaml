# Two fixed designs, 1 s on a coarse grid, CSV and markdown tables and two figures: a plain
# report of a few seconds (tests/report/test_report_interrupt.py, test_report_drawing.py).
name: tiny
vehicle: $vehicle
scenarios:
  - name: bump
    road: {type: bump, height: 0.05, start: 0.5, duration: 0.25}
    t_end: 1.0
    dt: 0.01
controllers:
  - {name: passive, type: passive}
  - {name: bs, type: backstepping, coordinates: physical, gains: {c: [40, 40, 40, 40]}}
outputs:
  tables: [csv, markdown]
  figures: [responses, force]
