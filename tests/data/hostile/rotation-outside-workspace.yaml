# expect: |psi|
trajectory: {type: point, target: [0, 0, 0.5]}
