format: dobtune-design/1
controller: dobc-reference-leaky
coordinates: scaled
omega: 36.40369170204039
observer: nominal
levelling: null
gains:
  c1: 0.939697622083987
  c2: 0.5000000249342009
  c3: 2.0348822418422814
  c4: 25.26364936292381
  lambda1: 15.507061260904262
  lambda2: 13.385940010745058
  eps1: 999.9925601770607
  eps2: 328.3283481867937
  k_ref: 1465.6097758405099
  c_ref: 1259.9268793790034
  c_sky_ref: 437.762631706382
  c_gnd_ref: 118.03900138431166
  leak_ref: 0.7030372044957421
vehicle:
  name: paper
  body_mass: 290.0
  wheel_mass: 59.0
  spring_stiffness: 16812.0
  tire_stiffness: 190000.0
  damping: 1000.0
provenance:
  produced_by: 'studies/road_law.yaml (`dobtune run studies/road_law.yaml`): dobc-reference-leaky tuned
    through typical on the paper''s bump and ISO C at 20 m/s (stationary) together, over body mass -20/0/+20%
    (worst goal-normalised ratio over scenarios x cars, 0.927, verified to 2.3e-11, every car stable;
    IPOPT stopped at its iteration limit: unconverged); docs/road-law.md'
  goal_met: 'issue 21''s goal on every part (independent simulation through typical): ISO C Wk 0.678x
    passive at tire load 1.476x and travel 0.986x; bump acc 0.397x within 5.3 cm and 987 N, tire in contact;
    stable at body mass -20%, 0, +20%'
