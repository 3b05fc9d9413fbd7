# expect: robot.drives.efficiency
robot: {drives: {efficiency: 1.5}}
