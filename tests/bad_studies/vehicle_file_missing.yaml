# expect: vehicle
# line: 5
# says: the file is missing
name: bad-vehicle-file
vehicle: configs/vehicles/no_such_car.yaml
controllers:
  - {name: passive, type: passive}
