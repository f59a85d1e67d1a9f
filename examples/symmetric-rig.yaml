# The paper's rig (examples/paper-rig.yaml) with the natural marker design: three markers
# evenly spaced, 120 degrees apart on a 380 mm circle (sides 658 mm). Their distances cannot
# tell them apart, so vision names them from a prior pose (the last measured pose, home at
# first, or `stewart-host measure --guess`); a prior within about 35 degrees of the true
# rotation about the platform's normal decides. Same joints, heights and limits as the paper's rig.
base_joints:
- [0.7878462024097664, -0.13891854213354426, 0.0]
- [0.7878462024097664, 0.13891854213354426, 0.0]
- [-0.2736161146605348, 0.7517540966287268, 0.0]
- [-0.5142300877492313, 0.6128355544951827, 0.0]
- [-0.5142300877492316, -0.6128355544951823, 0.0]
- [-0.27361611466053554, -0.7517540966287266, 0.0]
platform_joints:
- [0.38567256581192366, -0.45962666587138673, 0.0]
- [0.38567256581192366, 0.45962666587138673, 0.0]
- [0.20521208599540128, 0.563815572471545, 0.0]
- [-0.5908846518073247, 0.1041889066001584, 0.0]
- [-0.5908846518073249, -0.10418890660015802, 0.0]
- [0.2052120859954009, -0.5638155724715451, 0.0]
home_height: 0.9
leg_length_min: 0.75
leg_length_max: 1.35
markers:
- [0.38, 0.0, 0.0]
- [-0.18999999999999992, 0.3290896534380867, 0.0]
- [-0.19000000000000017, -0.3290896534380866, 0.0]
marker_radius: 0.1
leg_length_at_zero: [1.0366278669830273, 1.0366278669830273, 1.0366278669830273, 1.0366278669830273, 1.0366278669830273,
  1.0366278669830276]
