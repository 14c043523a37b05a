# expect: (file)
# says: empty
# Only comments: YAML reads this file as nothing at all.
