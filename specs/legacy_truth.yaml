# The seed's explicit damping law at 33 Hz on the true robot: the digital controller samples the
# damping (controller.damping: explicit) and holds its commands over each 0.03 s period; the
# multibody plant (Pinocchio ABA, Lie-group RK4) moves the robot under them.
#
# This is the finding of the truth plant: the seed's ripple is not an artefact of integrating the
# reduced loop. Under a zero-order hold a sampled damping torque gives exactly v+ = (1 - dt mu) v
# per mode; the bus mode has dt mu = 3.86 > 2, so the bus rate ripples at the Nyquist rate, bounded
# by the reaction-wheel torque limit, as on the reduced plant.
extends: legacy_explicit.yaml
name: legacy_truth
plant:
  model: multibody
  backend: pinocchio
