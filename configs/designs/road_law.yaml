format: dobtune-design/1
controller: dobc-reference-leaky
coordinates: scaled
omega: 36.40369170204039
observer: nominal
levelling: null
gains:
  c1: 6.330954963852773
  c2: 0.5000000000073885
  c3: 0.4999999985477261
  c4: 28.479405792191777
  lambda1: 19.92919852815824
  lambda2: 16.31911939426967
  eps1: 999.9995450127328
  eps2: 326.89009287623946
  k_ref: 840.59994497357
  c_ref: 1105.112200804132
  c_sky_ref: 296.31780980985803
  c_gnd_ref: 58.48891309761852
  leak_ref: 0.5961466826977527
vehicle:
  name: paper
  body_mass: 290.0
  wheel_mass: 59.0
  spring_stiffness: 16812.0
  tire_stiffness: 190000.0
  damping: 1000.0
provenance:
  produced_by: 'studies/road_law.yaml (`dobtune run studies/road_law.yaml`, main of Dec 24 2026): dobc-reference-leaky
    tuned through typical on the paper''s bump and ISO C at 20 m/s (stationary) together, over body mass
    -20/0/+20%: optimal, worst goal-normalised ratio 0.9153 over scenarios x cars, verified to 3.5e-11,
    every car stable; docs/road-law.md'
  goal_met: 'issue 21''s goal on every part (independent simulation through typical): ISO C Wk 0.686x
    passive at tire load 1.441x and travel 0.976x; bump acc 0.384x within 5.3 cm and 993 N, tire in contact;
    stable at body mass -20%, 0, +20%. Below the ISO band (n < 0.011 cycles/m) its travel grows: 18.5
    mm RMS with the band from 0.003 cycles/m (passive 13.3 mm)'
