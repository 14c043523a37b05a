# expect: scenarios.0.road.type
# line: 8
# A list where the road type (a name) belongs: was a TypeError traceback.
name: road-type-list
controllers:
  - {name: passive, type: passive}
scenarios:
  - {name: b, road: {type: [bump, step]}}
