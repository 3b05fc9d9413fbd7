# expect: robot.configuration
robot: {configuration: diagonal}
