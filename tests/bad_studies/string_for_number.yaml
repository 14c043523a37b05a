# expect: limits.travel
# line: 8
# says: expected a number
name: bad-string-for-number
controllers:
  - {name: passive, type: passive}
limits:
  travel: "8 cm"
