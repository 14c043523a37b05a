# expect: sweep.grid.name
# line: 8
# says: sweep key 'name' does not exist
name: bad-sweep-root
controllers:
  - {name: passive, type: passive}
sweep:
  grid: {name: [a, b]}
