format: dobtune-design/1
controller: dobc-reference
coordinates: scaled
omega: 36.73450293543789
observer: nominal
levelling: null
gains:
  c1: 0.5030262210130405
  c2: 0.5061187630259874
  c3: 19.119856026911624
  c4: 1.0000801849900227
  lambda1: 126.9264660316883
  lambda2: 129.00325656521605
  eps1: 1000.0
  eps2: 1000.0
  k_ref: 18094.527385033805
  c_ref: 1007.0010168109387
  c_sky_ref: 2821.921329105938
  c_gnd_ref: 514.9091500565592
vehicle:
  name: paper
  body_mass: 290.0
  wheel_mass: 59.0
  spring_stiffness: 16812.0
  tire_stiffness: 190000.0
  damping: 1000.0
provenance:
  produced_by: 'issue 21 (branch roadlaw3): Nelder-Mead over c1..c4, lambda, the reference car and
    omega in log space through typical (sampled-loop stationary ISO C Wk, penalties on travel RMS
    > 0.99x passive and tire-load RMS > 1.58x; stable at body mass -20%/+20%), from omega = 38,
    c = 0.5, 0.5, 18, 1 where the loop falls off like 1/w^2 above its 23 rad/s crossover;
    docs/road-law.md'
  goal_met: 'the ISO C part (Wk <= 0.75x passive at tire load <= 1.6x and travel <= 1x); not the
    bump (0.63x passive, the goal 0.5x): the design for ISO C alone, beside road_law.yaml'
