# expect: outputs.figures
# line: 8
# says: did you mean 'responses'
name: bad-figure
controllers:
  - {name: passive, type: passive}
outputs:
  figures: [respones, force]
