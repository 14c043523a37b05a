# expect: controllers
# says: missing key 'controllers'
name: bad-missing-controllers
limits: {travel: 0.08}
