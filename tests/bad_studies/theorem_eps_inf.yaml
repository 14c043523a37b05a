# expect: controllers.0.tune.fixed.eps1
# line: 11
# says: theorem
# With the theorem imposed (lambda_j > n_j*eps_j), eps fixed at inf is impossible.
name: bad-theorem-eps-inf
controllers:
  - name: dobc-tuned
    type: dobc
    coordinates: scaled
    tune:
      fixed: {eps1: inf}
limits: {theorem: true}
