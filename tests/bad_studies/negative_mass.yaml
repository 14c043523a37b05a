# expect: vehicle.body_mass
# line: 7
# says: expected a positive number
name: bad-negative-mass
vehicle:
  name: antigravity
  body_mass: -290
  wheel_mass: 59
  spring_stiffness: 16812
  tire_stiffness: 190000
  damping: 1000
controllers:
  - {name: passive, type: passive}
