# expect: sweep.zip
# line: 8
# says: equal length
name: bad-zip-lengths
controllers:
  - {name: passive, type: passive}
sweep:
  zip:
    vehicle.body_mass: [250, 290, 330]
    vehicle.damping: [900, 1100]
