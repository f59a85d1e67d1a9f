# Which tolerance matters most for the lab world (docs/study.md, "What the lab world's study
# found"): each sample is a lab rig whose joints, leg zeros and host cameras are off by seeded
# draws within the tolerances drawn below, watched by cameras whose timing is drawn too; the
# host is given the cameras with those errors (commissioning none). SI units.
#   stewart-study examples/study-lab-tolerances.yaml --out study-lab
description: which tolerance matters most in the lab world
world: lab
duration: 20.0             # s: the paper's trajectory
samples: 200
seed: 29                   # master seed: sample k's seed is SeedSequence(29).spawn(n)[k]
parameters:
  joint_tolerance: {uniform: [0.0, 0.002]}       # m: each base and platform joint coordinate within ±
  leg_zero_tolerance: {uniform: [0.0, 0.002]}    # m: each leg's length at zero extension within ±
  principal_point: {uniform: [0.0, 0.5]}         # px: each camera's cx, cy within ±
  camera_rotation: {uniform: [0.0, 0.0002]}      # rad: each camera turned within ± about its centre
  focal: {uniform: [0.0, 0.001]}                 # relative: fx, fy within ±
  baseline: {uniform: [0.0, 0.0001]}             # m: the right camera along the baseline within ±
  latency: {uniform: [0.005, 0.08]}              # s: exposure middle -> pose
  rate: {choice: [25.0, 50.0, 100.0]}            # Hz
  skew: {uniform: [0.0, 0.002]}                  # s: right exposure after the left (each view stamped)
  noise: {uniform: [1.0, 4.0]}                   # grey levels
