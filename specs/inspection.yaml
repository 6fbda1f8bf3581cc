# The reference inspection mission: UR3 on a compact bus circling the procedural reference
# satellite (bus, two solar panels, antenna dish; bounding radius 1.83 m) on a pole-to-pole
# helix 1 m outside it, bus pointing inward, camera 0.275 m from the system CoM looking at the
# surface. The digital controller runs at 33 Hz (controller.dt 0.03 s) with implicit damping and
# holds its actuator commands over each period; the robot is the multibody plant (Pinocchio ABA,
# Lie-group RK4). The bus flies its hardware (breve.hardware): twelve one-way 0.25 N thrusters
# fired in pulses of at least 10 ms and three 0.015 N m s reaction wheels that are plant state,
# the law's bus wrench allocated to them every period, momentum dumped by thruster couples
# (specs/inspection_ideal.yaml flies the idealised actuators instead). Gates: camera position
# error p99 < 0.2 m, coverage of the visible area > 0.99, wheels under capacity, thruster duty,
# allocation residual and propellant budget (the defaults).
name: inspection
simulation:
  duration: 1200.0
  termination: orbit_complete
  seed: 0
robot:
  model: ur3_box
target:
  mesh: satellite
inspection:
  mark_every: 10
  camera: {h_fov_deg: 60.0, v_fov_deg: 45.0, n_rays_h: 64, n_rays_v: 48, near: 0.05, far: 3.0}
guidance:
  orbit:
    clearance: 1.0
    revolutions: 5
    cruise_speed: 0.1
  startup:
    ramp_time: 20.0
  camera:
    standoff: 0.275
controller:
  dt: 0.03
  damping: implicit
  mode: coordinated
  # Gains for the robot and the rate (breve.control.tuning; `breve tune` reports them): each
  # task's damping rate asked in 1/s (controller.rates: CoM 0.5, bus, camera position and
  # rotation 5, null space 2; damping ratio 1) and shaped by the robot's inertia at every
  # decision, so the loop is the same on every robot. `controller.gains: spec` flies the
  # diagonal gains of controller.com, base.gains and ee.gains instead (the seed's law does).
  gains: auto
bus:
  thrusters: reference
  wheels: reference
plant:
  model: multibody
  backend: pinocchio
