# expect: robot.platform.mass
robot: {platform: {mass: -3.0}}
