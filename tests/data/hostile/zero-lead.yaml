# expect: robot.drives.screw_lead
robot: {drives: {screw_lead: 0}}
