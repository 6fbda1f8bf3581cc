# The inspection mission with the scan aim: the arm points the camera up to 30 deg off the bus's
# inward axis at the surface not yet seen (breve.guidance.scan); the bus keeps pointing inward.
extends: inspection.yaml
name: inspection_scan
guidance:
  camera:
    aim: scan
