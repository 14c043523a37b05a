# expect: (top level)
# says: expected a mapping
- name: x
  controllers: [{name: passive, type: passive}]
