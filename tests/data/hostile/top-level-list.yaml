# expect: expected a YAML mapping
- name: x
