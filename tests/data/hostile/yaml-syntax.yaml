# expect: YAML syntax error
controller: {type: gpc
plant: [
