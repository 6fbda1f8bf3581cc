# The inspection mission with the scan aim (breve.guidance.scan), on the reference bus hardware:
# the bus keeps pointing inward and the arm swings the camera up to 30 deg off that axis, toward
# the surface not yet seen (candidate aims scored by Embree every 3 s). That fills the gaps
# between helix turns, so the helix here has 3 turns instead of the reference's 5: coverage
# reaches 0.99 at 246 s, 0.63 of the inward aim's 387 s on specs/inspection.yaml, while the inward
# aim on this 3-turn helix ends at 0.985 and fails the coverage gate. (On the 5-turn helix the
# scan aim reaches 0.99 at 380 s: there the path, not the aim, decides when the last of the
# surface, the bus's underside, comes into sight.) examples/scan_vs_inward.py measures all four.
#
# The swing is slewed gently: each swing moves the arm, whose reaction the bus's wheels take. At
# the scan defaults (6 deg/s, 3 deg/s^2) the wheels fill to their capacity and the bus's pointing
# error reaches 1.75 deg (gates 1 and 1 deg); at 2.5 deg/s and 0.3 deg/s^2 they reach 0.34 of it
# and 0.47 deg, for 3 s more to coverage 0.99. (max_rate^2 / cone stays below max_accel: the
# slew's braking at the cone's edge then holds the swing inside the cone, breve.guidance.scan.)
extends: inspection.yaml
name: inspection_scan
guidance:
  orbit:
    revolutions: 3
  camera:
    aim: scan
    scan:
      max_rate_deg: 2.5
      max_accel_deg: 0.3
