# expect: aliases
a: &a [1,1,1,1,1,1,1,1]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a]
base: ../../../configs/paper/absolute.yaml
grid: {controller.prediction_horizon: *b}
