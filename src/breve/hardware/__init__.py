"""Flyable bus hardware: thrusters fired in pulses, reaction wheels as plant state, allocation.

- :mod:`breve.hardware.layout`: the hardware as arrays (``bus_hardware(spec.bus)``);
- :mod:`breve.hardware.presets`: the reference bus's layout and where its numbers come from;
- :mod:`breve.hardware.allocation`: the law's bus wrench to on-times and wheel torques, pulse
  modulation, momentum dumping;
- :mod:`breve.hardware.plant`: the gyrostat's wheel state and the pulse edges in the plant.
"""
