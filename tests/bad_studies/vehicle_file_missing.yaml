# expect: vehicle
# line: 5
# says: no such file
name: bad-vehicle-file
vehicle: configs/vehicles/no_such_car.yaml
controllers:
  - {name: passive, type: passive}
