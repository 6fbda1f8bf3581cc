# The inspection mission with the scan aim (breve.guidance.scan): the bus keeps pointing inward
# and the arm swings the camera up to 30 deg off that axis, toward the surface not yet seen
# (candidate aims scored by Embree every 3 s). That fills the gaps between helix turns, so the
# helix here has 3 turns instead of the reference's 5: coverage reaches 0.99 at 284 s, 0.67 of
# the inward aim's 422 s on specs/inspection.yaml, while the inward aim on this 3-turn helix ends
# at 0.979 and fails the coverage gate. (On the 5-turn helix the scan aim reaches 0.99 at 389 s:
# there the path, not the aim, decides when the last of the surface, the bus's underside, comes
# into sight.) examples/scan_vs_inward.py measures all four.
extends: inspection_ideal.yaml
name: inspection_scan
guidance:
  orbit:
    revolutions: 3
  camera:
    aim: scan
