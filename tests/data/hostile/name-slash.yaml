# expect: name
name: a/b
