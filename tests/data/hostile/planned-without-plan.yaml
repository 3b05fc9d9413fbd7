# expect: needs a plan section
trajectory: {type: planned}
