# expect: name
# line: 4
# An absolute name would write anywhere on the machine.
name: /tmp/x
controllers:
  - {name: passive, type: passive}
