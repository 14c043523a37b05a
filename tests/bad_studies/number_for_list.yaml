# expect: controllers
# line: 5
# says: expected a list
name: bad-number-for-list
controllers: 3
