# The paper's rig (Zuo, Wu, Gruver): a 6-6 Stewart platform, base radius 0.8 m, platform
# radius 0.6 m, three circular markers of radius 100 mm on the platform. SI units: metres.
#
# Where the paper is silent, chosen here:
# - joint layout: base joints in pairs centred on 0, 120, 240 deg, platform joints in pairs
#   centred on 60, 180, 300 deg, each pair's joints 20 deg apart (the usual 6-6 hexapod);
#   leg i joins base joint i to platform joint i (the ones facing each other);
# - home_height 0.9 m: home leg length 1.0366 m, legs about 50 deg from horizontal;
# - leg_length_min/max 0.75/1.35 m: the paper's whole trajectory (x, y 150 mm, z 50 mm,
#   alpha, beta 5 deg, theta 10 deg, all at once) needs 0.804-1.319 m, plus margin;
# - markers: a scalene triangle (sides 652, 708, 638 mm) so each marker is told apart by
#   its distances to the others, all in the platform's plane (z = 0);
# - leg_length_at_zero: the home-pose leg lengths (extension 0 at home, the paper's eq. 8);
# - tolerance: every joint and leg zero built within +-2 mm (ordinary machining and assembly;
#   it sets how far the vision correction may go, docs/correction.md).
#
# Regenerate with host.geometry.six_six_layout(0.8, 0.6, radians(20), radians(20), 0.9, 0.75,
# 1.35, markers, 0.1).with_changes(tolerance=0.002).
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
- [0.4, 0.0, 0.0]
- [-0.15, 0.35, 0.0]
- [-0.25, -0.28, 0.0]
marker_radius: 0.1
leg_length_at_zero: [1.0366278669830273, 1.0366278669830273, 1.0366278669830273, 1.0366278669830273, 1.0366278669830273,
  1.0366278669830276]
tolerance: 0.002
