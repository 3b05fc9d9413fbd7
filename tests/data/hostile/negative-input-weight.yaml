# expect: controller.input_weight
controller: {type: gpc, input_weight: -1.0e-5}
