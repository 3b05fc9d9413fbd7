# expect: controller
controller: {type: lqr}
