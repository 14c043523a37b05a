# expect: limts
# line: 7
# says: did you mean 'limits'
name: bad-unknown-top
controllers:
  - {name: passive, type: passive}
limts: {travel: 0.08}
