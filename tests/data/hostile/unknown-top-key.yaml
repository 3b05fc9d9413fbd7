# expect: colour: unknown key
name: x
colour: red
