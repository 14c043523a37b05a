# expect: scenarios.1.name
# line: 8
# also: unknown scenario 'a'
# A null name for a scenario the tune block refers to: was a TypeError in the did-you-mean.
name: null-scenario-name
scenarios:
  - {name: b}
  - name: null
controllers:
  - {name: dobc-robust, type: dobc, coordinates: scaled, tune: {aggregate: mean, scenarios: [a]}}
