# The reference inspection mission on flyable bus hardware (breve.hardware): twelve one-way
# 0.25 N thrusters fired in pulses of at least 10 ms, three reaction wheels of 0.015 N m s that
# are plant state, the law's bus wrench allocated to them every period (DAQP), and momentum
# dumping by thruster couples. The idealised per-axis limits of specs/inspection.yaml are the
# hardware's own here, so they are dropped.
extends: inspection.yaml
name: inspection_flyable
controller:
  base:
    torque_limit: null
    thrust_limit: null
bus:
  thrusters: reference
  wheels: reference
