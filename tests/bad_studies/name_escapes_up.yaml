# expect: name
# line: 4
# A name is a folder under the results root: '../evil' would write beside it.
name: ../evil
controllers:
  - {name: passive, type: passive}
