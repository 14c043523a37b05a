# Six independent mistakes: all six are reported in one go.
# errors: 6
name: several-errors
limts: {travel: 0.08}
vehicle:
  body_mass: -290
  wheel_mass: 59
  spring_stiffness: 16812
  tire_stiffness: 190000
  damping: 1000
controllers:
  - name: a
    type: dobcc
  - name: b
    type: backstepping
    gains: {c: [40, 40, 40]}
  - name: c
    type: backstepping
    tune:
      bounds: {c1: [10, 1]}
solver: {max_iter: "many"}
