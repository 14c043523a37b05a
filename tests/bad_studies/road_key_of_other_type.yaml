# expect: scenarios.0.road.height
# line: 9
# says: unknown key 'height'
name: bad-road-key
scenarios:
  - name: rough
    road:
      type: iso8608
      height: 0.05
controllers:
  - {name: passive, type: passive}
