# expect: (file)
# line: 7
# says: not valid YAML
name: bad-syntax
controllers:
  - {name: passive, type: passive
limits: {travel: 0.08}
