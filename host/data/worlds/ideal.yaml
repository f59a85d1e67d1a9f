# The ideal world (docs/world.md): the simulation before worlds existed. The host is given the
# true cameras, images are instantaneous and delivered the moment they are exposed, the two
# cameras expose together, nothing drifts, warms or is lost. The true geometry is the nominal
# plus seeded manufacturing errors up to 2 mm per joint coordinate and leg zero.
description: the host's cameras are the true ones; instant images, no skew, no drift
truth:
  manufacturing_error: 0.002
  cameras: ../paper-cameras.yaml
host:
  cameras: ../paper-cameras.yaml
cameras:
  rate: 50.0
  exposure: 0.0
  latency: 0.0
  skew: 0.0
  jitter: 0.0
  drop: 0.0
  mount_drift: [0.0, 0.0]
  noise: 2.0
  blur: 0.8
legs:
  warming: 0.0
since_calibration: 0.0
