# expect: controllers.0.controler
# line: 8
# says: unknown key 'controler'
name: bad-unknown-controller-key
controllers:
  - name: dobc-fixed
    type: dobc
    controler: dobc
    coordinates: scaled
