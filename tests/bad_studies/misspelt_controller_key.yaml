# expect: controllers.0.coordinats
# line: 8
# says: did you mean 'coordinates'
name: bad-misspelt-controller-key
controllers:
  - name: dobc-fixed
    type: dobc
    coordinats: scaled
