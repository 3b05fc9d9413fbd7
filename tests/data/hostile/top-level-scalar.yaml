# expect: expected a YAML mapping
just a string
