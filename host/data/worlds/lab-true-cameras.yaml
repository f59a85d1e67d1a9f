# The lab world's TRUE cameras (docs/world.md): two Basler ace acA1300-200um (onsemi PYTHON 1300,
# 1280x1024 px of 4.8 um, global shutter, USB 3.0) with 8 mm C-mount lenses (f = 8 / 0.0048 =
# 1667 px), hardware-triggered together, on aluminium tripods where the paper's cameras stood
# (examples/paper-cameras.yaml: 2.8 m from the platform, 50 deg above its plane, 90 deg apart
# in azimuth). Only the simulation knows this file; the host is given lab-board-cameras.yaml,
# what a board calibration of these cameras leaves (python -m calibration.presets lab).
# Every marker stays at least 20 px inside both images over the paper's workspace; markers are
# about 55 px in radius. Principal points a few px off centre, fx != fy by 0.03 %, modest barrel
# distortion, different per camera, as a real pair.
image_size: [1280, 1024]
cameras:
- name: left
  K:
  - [1667.4, 0.0, 643.1]
  - [0.0, 1666.9, 509.6]
  - [0.0, 0.0, 1.0]
  dist: [-0.082, 0.11, 0.0003, -0.0002, 0.0]
  R:
  - [0.7071067811865476, -0.7071067811865475, 0.0]
  - [-0.5416752204197018, -0.541675220419702, -0.6427876096865394]
  - [0.45451947767204365, 0.45451947767204376, -0.7660444431189781]
  t: [0.0, 0.5785088487178852, 3.4894399988070806]
- name: right
  K:
  - [1669.8, 0.0, 636.2]
  - [0.0, 1670.3, 514.3]
  - [0.0, 0.0, 1.0]
  dist: [-0.078, 0.095, -0.0002, 0.0004, 0.0]
  R:
  - [0.7071067811865475, 0.7071067811865476, 0.0]
  - [0.541675220419702, -0.5416752204197018, -0.6427876096865394]
  - [-0.45451947767204376, 0.45451947767204365, -0.7660444431189781]
  t: [0.0, 0.5785088487178854, 3.4894399988070806]
