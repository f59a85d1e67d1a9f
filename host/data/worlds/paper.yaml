# The paper's world (docs/world.md): Zuo, Wu and Gruver's two 768x576 CCD cameras (their placement
# as examples/paper-cameras.yaml chooses it) on a frame grabber: 12.5 Hz, a field-long exposure,
# about 80 ms from exposure to a measured pose, cameras not genlocked, a lab with windows. The
# host is given the cameras file a board calibration of them leaves, with the board, the lighting
# and the images of the time (python -m calibration.presets paper made it). SI units.
description: the paper's 768x576 CCD cameras, 12.5 Hz, 80 ms to a pose, board-calibrated
truth:
  manufacturing_error: 0.002   # m, per joint coordinate and leg zero, seeded by --seed
  cameras: ../paper-cameras.yaml
host:
  cameras: paper-board-cameras.yaml
cameras:
  rate: 12.5            # Hz: every other CCIR frame, what the paper's image processing kept up with
  exposure: 0.020       # s: one CCIR field (1/50 s), no electronic shutter
  latency: 0.080        # s: field readout, frame grabber, transfer to the PC and the measurement
  skew: 0.010           # s: free-running cameras, fields 0-20 ms apart; the expected 10 ms
  jitter: 0.001         # s: timestamps taken in the grabber's interrupt on a desktop OS
  drop: 0.01            # share of pairs lost: missed fields
  mount_drift: [2.8e-8, 2.8e-8]   # rad/s: 0.1 mrad/h, tripods in a lab with windows
  noise: 3.0            # grey levels: an analogue CCD signal digitised to 8 bits
  blur: 1.2             # px: interlace, the analogue bandwidth, a cheap lens
  lighting:
    amplitude: 0.10     # daylight through the windows
    period: 600.0       # s
legs:
  expansion: 1.2e-5     # 1/K, steel cylinders
  warming: 1.4e-3       # K/s: 5 K/h while the hydraulic oil warms up
since_calibration: 3600.0   # s
