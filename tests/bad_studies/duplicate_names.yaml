# expect: controllers
# line: 5
# says: duplicate name 'twin'
name: bad-duplicate-names
controllers:
  - {name: twin, type: passive}
  - {name: twin, type: backstepping}
