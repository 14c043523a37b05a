# expect: scenarios.0.dt
# says: 1e+07 samples
# also: at most 1000000 output samples
# t_end 100 s at dt 1e-5 s: 10^7 samples per signal.
name: grid-too-large
controllers:
  - {name: passive, type: passive}
scenarios:
  - {name: long, t_end: 100, dt: 1.0e-5}
