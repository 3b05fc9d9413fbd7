# expect: __import__
base: ../../../configs/paper/absolute.yaml
grid: {controller.prediction_horizon: [10]}
gates: ["__import__('os').system('echo pwned') < 1"]
