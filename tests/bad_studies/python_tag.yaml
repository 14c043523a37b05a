# expect: (file)
# line: 4
# says: tag
name: !!python/object/apply:os.system ["echo hi"]
controllers:
  - {name: passive, type: passive}
