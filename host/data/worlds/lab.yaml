# The lab world (docs/world.md names and justifies every figure): the paper's rig watched by two
# industrial cameras, hardware-triggered, on aluminium tripods, in an air-conditioned lab, half
# an hour after the cameras and the geometry were calibrated. The host is given the cameras file
# a board calibration of them leaves (python -m calibration.presets lab made it). SI units.
description: two Basler acA1300-200um, hardware-triggered, board-calibrated; 50 Hz, 10 ms latency
truth:
  manufacturing_error: 0.002   # m, per joint coordinate and leg zero, seeded by --seed
  cameras: lab-true-cameras.yaml
host:
  cameras: lab-board-cameras.yaml
cameras:
  rate: 50.0            # Hz, the host's default vision rate (the camera does 203 fps)
  exposure: 0.002       # s: bright markers under the ring lights at f/4
  latency: 0.010        # s, exposure middle -> pose: half the exposure, readout, USB 3 transfer, driver, measuring
  skew: 1.0e-5          # s: one trigger line to both cameras; their exposure-start delays differ
  jitter: 5.0e-5        # s: the host stamps the trigger it sends (Linux, no real-time kernel)
  drop: 0.001           # share of pairs lost: incomplete USB 3 grabs on a loaded host
  mount_drift: [1.4e-8, 0.8e-8]   # rad/s: 0.05 and 0.03 mrad/h, aluminium tripods in air conditioning
  noise: 2.0            # grey levels: shot noise at the markers' level
  blur: 0.7             # px: an 8 mm lens at f/4 on 4.8 um pixels
  lighting:
    amplitude: 0.03     # the ceiling lights and the daylight change the scene by a few %
    period: 1200.0      # s
legs:
  expansion: 1.2e-5     # 1/K, steel cylinders
  warming: 1.4e-3       # K/s: 5 K/h while the hydraulic oil warms up
since_calibration: 1800.0   # s
