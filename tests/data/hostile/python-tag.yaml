# expect: unsupported YAML tag
name: !!python/object/apply:os.system ["echo pwned"]
