# expect: controllers.0.type
# line: 7
# says: did you mean 'dobc'
name: bad-enum
controllers:
  - name: dobc-fixed
    type: dobcc
