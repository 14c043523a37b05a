# expect: controllers.0.gains.c
# line: 8
# says: expected a list of 4 numbers
name: bad-gain-count
controllers:
  - name: backstepping-fixed
    type: backstepping
    gains: {c: [40, 40, 40]}
