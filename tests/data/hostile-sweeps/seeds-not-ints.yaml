# expect: seeds
base: ../../../configs/paper/absolute.yaml
seeds: [zero]
