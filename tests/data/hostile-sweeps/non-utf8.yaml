# expect: not UTF-8
name: swéep
