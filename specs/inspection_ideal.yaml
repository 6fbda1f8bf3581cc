# The reference inspection mission on idealised bus actuators: a force per bus axis either way
# (2 N) and a torque per bus axis (0.05 N m), with no wheel state and no momentum dumping. What
# the reference mission flew before the bus had hardware; its wheels store 6.53x the 0.05 N m s
# capacity (resources.wheel_capacity), so it fails the wheel gate: kept to compare against.
extends: inspection.yaml
name: inspection_ideal
bus:
  thrusters: null
  wheels: null
controller:
  base:
    torque_limit: 0.05
    thrust_limit: 2.0
