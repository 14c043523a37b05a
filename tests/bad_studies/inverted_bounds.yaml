# expect: controllers.0.tune.bounds.c1
# line: 10
# says: low < high
name: bad-inverted-bounds
controllers:
  - name: backstepping-tuned
    type: backstepping
    tune:
      bounds:
        c1: [10, 1]
