# The reference inspection mission flown on its navigation: a gyro (HG4930 class), a star tracker
# (BCT NST class, 1 Hz, 0.1 s late), 18-bit joint and motor encoders and a close-range lidar (1 cm
# + 0.1 % of range, 1 Hz, 0.2 s late) feed the attitude and gyro-bias MEKF and the relative CoM
# filter, each late sample fused at the time it was taken
# (breve.navigation); the controller and guidance act on their estimate (navigation.control),
# the camera marks coverage where it truly is, and the run is gated on the estimates' errors too.
extends: inspection.yaml
name: inspection_nav
navigation:
  enabled: true
  control: true
