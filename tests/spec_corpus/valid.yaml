# Positive control of the bad-input corpus: a valid mission spec with non-default values.
# (The robot stays the shipped ur3_box so that the spec can also be run; its frames and initial
# arm are given explicitly.)
name: corpus-valid
simulation:
  duration: 120.0
  termination: duration
  seed: 7
robot:
  model: ur3_box
  bus_frame: bus
  ee_frame: flange
  camera_frame: camera
  initial_arm: [0.1, -1.4, 1.4, -1.5, -1.5, 0.1]
target:
  mesh: sphere
  radius: 0.8
guidance:
  orbit:
    clearance: 0.7
    revolutions: 3.0
    tilt: 0.2
    cruise_speed: 0.05
  startup:
    ramp_time: 10.0
  lookahead: 0.4
  camera:
    standoff: 0.3
controller:
  dt: 0.01
  damping: explicit_substeps
  damping_options:
    substeps: 2
  delay: 1
  mode: base
  com:
    K: 0.4
    D: 1.5
    F_max: 1.0
  base:
    gains:
      K: [1.5, 1.5, 2.5]
      D: 1.8
    derate:
      gain: true
    torque_limit: 0.5
    thrust_limit: 1.5
  ee:
    gains:
      K_pos: [15.0, 15.0, 25.0]
      K_rot: 0.8
      D_pos: 8.0
      D_rot: [0.1, 0.1, 0.3]
    integral:
      enabled: true
      K_i: 0.5
      limit: 0.1
  conditioning:
    low: 0.02
    high: 0.08
    floor: 0.3
  reconstruction:
    onset: 0.03
    lambda_max: 0.02
  v_max: 3.0
  joint_limit_clip: false
plant:
  model: multibody
  backend: pinocchio
  dt: 0.005
  integrator: euler
  momentum_projection: false
logging:
  segment_steps: 200
  out_dir: corpus_runs
metrics:
  window_start: 30.0
  gates:
    - name: camera_position_error_p99
      signal: pe_err
      reduction: p99
      op: "<"
      limit: 0.1
      unit: m
      label: camera position error, 99th percentile
    - name: near_singular_fraction
      signal: s_min_J
      reduction: frac_below
      threshold: 0.02
      op: "<="
      limit: 0.05
