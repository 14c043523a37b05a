# expect: sweep.grid.limits.travle
# line: 9
# says: did you mean 'limits.travel'
name: bad-sweep-key
controllers:
  - {name: passive, type: passive}
sweep:
  grid:
    limits.travle: [0.06, 0.08]
