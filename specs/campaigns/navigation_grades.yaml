# What each sensor's grade costs the reference mission flown on its navigation
# (specs/inspection_nav.yaml, 655 s): one sensor changed per case from the defaults (HG4930-class
# gyro, BCT NST-class star tracker, 1 cm + 0.1 % of range lidar at 1 Hz). The README's table is
# this campaign's results:
#
#   breve campaign specs/campaigns/navigation_grades.yaml --out runs/navigation_grades
name: navigation_grades
description: >
  The reference mission on its navigation, one sensor's grade changed per case: camera error and
  coverage against the lidar's noise, the star tracker's and the gyro's.
base: ../inspection_nav.yaml
zip:
  navigation.sensors.relative.sigma_0:            [0.01,  0.003,  0.03,  0.1,   0.01,  0.01]
  navigation.sensors.relative.sigma_per_m:        [0.001, 0.0003, 0.003, 0.01,  0.001, 0.001]
  navigation.sensors.star_tracker.cross_boresight: [6.0,  6.0,    6.0,   6.0,   30.0,  6.0]
  navigation.sensors.star_tracker.about_boresight: [40.0, 40.0,   40.0,  40.0,  200.0, 40.0]
  navigation.sensors.gyro.angle_random_walk:      [0.04,  0.04,   0.04,  0.04,  0.04,  0.3]
  navigation.sensors.gyro.bias_instability:       [0.25,  0.25,   0.25,  0.25,  0.25,  5.0]
