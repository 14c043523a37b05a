# expect: controler
# line: 6
# says: did you mean 'controllers'
# also: missing key 'controllers'
name: bad-controllers-typo
controler:
  - {name: passive, type: passive}
