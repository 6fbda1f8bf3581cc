# expect: \[plant\.integrator\].*'implicitfast' is MuJoCo's.*pinocchio
# line: 5
plant:
  backend: pinocchio
  integrator: implicitfast
