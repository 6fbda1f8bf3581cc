# expect: \[controller\.damping_options\.rtol\].*written as the deprecated 'integrator\.options\.rtol'
# line: 5
integrator:
  options:
    rtol: [1.0e-6, 1.0e-8]
