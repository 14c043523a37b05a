# expect: controllers.0.tune.initial.leak_ref
# line: 9
# says: a positive number
name: bad-negative-initial
controllers:
  - name: leaky-tuned
    type: dobc-reference-leaky
    tune:
      initial: {leak_ref: -1.0}
