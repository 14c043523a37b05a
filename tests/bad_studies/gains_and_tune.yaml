# expect: controllers.0
# line: 6
# says: either gains: or tune:
name: bad-gains-and-tune
controllers:
  - name: dobc-both
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1, 1]}
    tune: {}
