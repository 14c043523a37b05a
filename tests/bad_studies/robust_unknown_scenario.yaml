# expect: controllers.0.tune.scenarios
# line: 12
# says: did you mean 'bump'
name: bad-robust-scenario
scenarios:
  - name: bump
  - name: step
    road: {type: step}
controllers:
  - name: dobc-robust
    type: dobc
    tune: {aggregate: max, scenarios: [bumpp]}
