# Planning around an obstacle and within the drives' limits (paper §3.3: "the presented simple
# trajectory planning ... can solve avoidance of obstacles"), for
#   gpcbench plan configs/examples/plan-obstacle.yaml --out plans
#
# A 60 x 16 mm bar lies across the straight line from the start to the end. The planner keeps
# the platform's footprint (its 80 mm hub: a 56.6 mm circle around the centre) 5 mm clear of it
# at every sample and between samples, inside the workspace, with every planned drive force
# within 40 N, and still arrives at rest at the end at
# N_max. The obstacle enters every shrinking-horizon solve as half-planes linearized about the
# previous solve's plan (sequential convex programming), solved by the controller's own
# constrained square-root solver (dual active set on the QR factor).
#
# Move the bar onto the end pose (--set "plan.obstacles=[{type: circle, center: [0.08, 0.08],
# radius: 0.01}]") and the plan exits 1 naming the obstacle; shorten plan.duration below what
# the force limits allow and it names the shortest duration that works.
# configs/examples/plan-obstacle-track.yaml tracks this plan with incremental GPC.
name: plan-obstacle
description: >-
  Incremental-model plan (2.5 s) from (-80, -80) mm to (80, 80) mm, +5 deg, around a bar across
  the straight line, 5 mm clearance, drive forces within 40 N.
robot:
  configuration: vertical
plan:
  start: [-0.08, -0.08, 0.0]         # [m, m, rad], at rest
  end: [0.08, 0.08, 0.087266]        # [m, m, rad] (5 deg)
  duration: 2.5                      # N_max = 125 samples
  min_horizon: 15
  variant: incremental               # k = 3: continuous drive forces, arrival at rest in v and a
  output_weight: 1.0
  input_weight: 1.0e-7               # lambda_u [s/N]
  hold: 1.0
  obstacles:
    - {type: box, center: [0.0, 0.0], size: [0.06, 0.016], angle: -0.785398}   # across the line
  clearance: 0.005                   # [m] between the footprint and the obstacle
  drive_force_max: 40.0              # [N] hard limit of every planned drive force (this plan: 27.0 N)
simulation:
  sample_time: 0.02
