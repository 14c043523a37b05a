# expect: solver.starts
# line: 7
# says: expected an integer
name: bad-starts
controllers:
  - {name: backstepping-tuned, type: backstepping, tune: {}}
solver: {starts: 2.5}
