# The reference inspection mission: UR3 on a compact bus circling the target on a pole-to-pole
# helix, bus pointing inward, camera at 0.275 m from the system CoM, imex_euler at dt 0.03 s.
name: inspection
simulation:
  dt: 0.03
  duration: 1200.0
  termination: orbit_complete
  seed: 0
robot:
  model: ur3_box
target:
  mesh: sphere
  radius: 1.0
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
  mode: coordinated
  base:
    gains: {K: 2.0, D: 2.0}
    derate: {gain: false}
    torque_limit: 0.05
integrator:
  name: imex_euler
