name: paper-incremental
description: 'Incremental GPC, N=10, Nu=9, No=1, lambda_u=5e-6 s/N (SI), vertical
  robot, gravity model 10 % low and viscous drive friction: the steady-state error
  converges to zero (paper Fig. 6).'
robot:
  configuration: vertical
  gravity: 9.81
  geometry:
    guide_half_distance_x: 0.35
    guide_half_distance_z: 0.35
    arm_length: 0.55
    stroke: 0.2
    workspace:
    - 0.12
    - 0.12
    - 0.17453292519943295
  platform:
    mass: 3.0
    inertia: 0.12
    sleeve_inertia: 0.0002
  drives:
    carriage_mass: 0.8
    motor_inertia: 1.1e-06
    gear_ratio: 3.0
    screw_lead: 0.01
    screw_inertia: 4.6e-06
    efficiency: 0.85
    peak_torque: 0.1
plant:
  payload_mass: 0.0
  payload_inertia: 0.0
  mass_error: 0.0
  gravity_model_error: -0.1
  friction:
    coulomb: 0.0
    viscous: 20.0
    stiction: 0.0
    stribeck_velocity: 0.001
    smoothing_velocity: 0.0005
  encoders:
    counts_per_rev: 2000
    zero_offsets:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    noise: 0.0
  external_force:
  - 0.0
  - 0.0
  - 0.0
  current_lag: 0.0
  integrator:
    method: rk4
    substeps: 10
controller:
  type: gpc
  variant: incremental
  prediction_horizon: 10
  control_horizon: 9
  insensitivity_horizon: 1
  output_weight: 1.0
  input_weight: 5.0e-06
  inputs: drives
  linearization: difference
  kappa: 1.0e-08
  gravity_feedforward: true
  discretization:
    method: series
    order: 12
  observer:
    type: kalman
    measurement_std: 1.5e-06
    rotation_measurement_std: 5.0e-06
    jerk_std: 1000.0
    rotation_jerk_std: 3000.0
trajectory:
  hold: 0.5
  type: point
  start:
  - 0.0
  - 0.0
  - 0.0
  target:
  - 0.05
  - 0.05
  - 0.05
  duration: 0.5
simulation:
  sample_time: 0.02
  duration: null
  seed: 0
  steady_state_window: 0.2
  settle_time: 1.0
  initial_pose_offset:
  - 0.0
  - 0.0
  - 0.0
  safety:
    max_drive_force: 160.0
    position_limit:
    - 0.15
    - 0.15
    rotation_limit: 0.2617993877991494
    max_condition_number: 50.0
    max_tracking_error: 0.05
    max_saturated_steps: null
plan: null
