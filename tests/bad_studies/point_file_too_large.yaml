# expect: scenarios.0.dt
# says: point file too large
# 900001 samples (within the sample limit), but a tuned point stores two trajectories of 11 series.
name: point-file-too-large
controllers:
  - {name: dobc-tuned, type: dobc, coordinates: scaled, tune: {}}
scenarios:
  - {name: long, t_end: 9, dt: 1.0e-5}
