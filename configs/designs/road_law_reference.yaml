format: dobtune-design/1
controller: dobc-reference
coordinates: scaled
omega: null
observer: nominal
levelling: null
gains:
  c1: 2.087578442504171
  c2: 0.4988398899657347
  c3: 179.95086954312114
  c4: 0.49581435287836795
  lambda1: 67.02924896512742
  lambda2: 52.604821591374616
  eps1: 20.999351927613557
  eps2: 21.87208942233111
  k_ref: 15235.070339164935
  c_ref: 1090.6145484535184
  c_sky_ref: 2549.677662815458
  c_gnd_ref: 532.7238979772533
vehicle:
  name: paper
  body_mass: 290.0
  wheel_mass: 59.0
  spring_stiffness: 16812.0
  tire_stiffness: 190000.0
  damping: 1000.0
provenance:
  produced_by: 'issue 21 (branch roadlaw2): Nelder-Mead over the 12 gains in log space
    through typical (sampled-loop stationary ISO C Wk, penalties on travel RMS > 0.99x
    passive, tire-load RMS > 1.58x, bump acc > 0.48x, bump peaks; stable at body mass
    -20%/+20%); docs/road-law.md'
  goal_met: 'all but ISO C Wk <= 0.75x passive (0.81x); the bump 0.499x is noise-free, 0.539x with typical''s sensor noise'
