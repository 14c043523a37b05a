# Body mass from -20% to +20% of the published 290 kg: the proposed law tuned for each car,
# beside the passive car and the computable fixed design.
name: sweep_vehicle
description: Body mass -20% to +20% (232 to 348 kg), passive against the tuned proposed law.
vehicle: configs/vehicles/paper.yaml
scenarios:
  - name: bump
controllers:
  - name: passive
    type: passive
  - name: dobc-scaled
    type: dobc
    coordinates: scaled
    gains: {c: [40, 40, 40, 40], lambda: [200, 200], epsilon: [1.0, 1.0]}
  - name: dobc-tuned
    type: dobc
    coordinates: scaled
    tune: {}
limits: {travel: 0.08, force: 2500}
solver: {starts: 4, seed: 0, max_iter: 50}
sweep:
  grid:
    vehicle.body_mass: [232.0, 261.0, 290.0, 319.0, 348.0]
outputs:
  figures: [sweep, responses]
