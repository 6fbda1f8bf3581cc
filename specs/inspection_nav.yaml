# The reference inspection mission with its navigation filters flying along: a gyro (HG4930
# class), a star tracker (BCT NST class, 1 Hz), 18-bit joint encoders and a close-range lidar
# (1 cm + 0.1 % of range, 1 Hz) feed the attitude and gyro-bias MEKF and the relative CoM filter
# (breve.navigation). They log their errors against the truth and are gated on them; the
# controller, guidance and keep-out still fly on the true state (the next step of navigation).
extends: inspection.yaml
name: inspection_nav
navigation:
  enabled: true
