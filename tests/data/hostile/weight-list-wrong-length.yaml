# expect: input_weight has 2 values
controller: {type: gpc, input_weight: [1.0e-5, 2.0e-5]}
