# expect: outside the workspace
trajectory: {type: line, start: [0, 0, 0], end: [0.3, 0, 0]}
