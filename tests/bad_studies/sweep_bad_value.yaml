# expect: vehicle.body_mass
# says: sweep case 1
# The key exists, but the second swept value is not a mass.
name: bad-sweep-value
controllers:
  - {name: passive, type: passive}
sweep:
  grid:
    vehicle.body_mass: [290.0, -1.0]
