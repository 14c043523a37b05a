# expect: sweep
# says: 1000000 points
# also: at most 1000 points
# 6 keys x 10 values: counted from the lengths and refused before anything is expanded.
name: too-many-points
controllers:
  - {name: passive, type: passive}
sweep:
  grid:
    vehicle.body_mass: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    vehicle.wheel_mass: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    vehicle.damping: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    vehicle.spring_stiffness: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    vehicle.tire_stiffness: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
    limits.travel: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
