# The paper's stereo set-up (Zuo, Wu, Gruver §4): two 768x576 CCD cameras about 2.8 m from
# the platform, for examples/paper-rig.yaml. Schema (docs/files.md): R base -> camera, t metres,
# x_cam = R X_base + t, OpenCV intrinsics and distortion (k1, k2, p1, p2, k3).
#
# Where the paper is silent, chosen here:
# - both cameras aim at the platform centre at home (0, 0, 0.9 m in the base frame) from
#   2.8 m, 50 deg above the platform plane, on either side of the -Y axis, 90 deg apart in
#   azimuth (left at azimuth -135 deg, right at -45 deg): the rays meet at 54 deg, baseline
#   2.55 m, so depth is as well measured as the lateral directions; the markers are seen at
#   a tilt of about 40 deg, where the eccentricity bias is largest (about 0.7 px);
# - focal length about 1100 px (a 9.5 mm lens on a 1/2" CCD with 8.6 um pixels): every
#   marker stays at least 24 px inside both images over the whole workspace (x, y +-150 mm,
#   z +-50 mm, alpha, beta +-5 deg, theta +-10 deg, all at once); markers are 36 px in
#   radius (25 px across the short axis);
# - principal points a few pixels off centre, fx != fy by 0.2 %, and modest barrel
#   distortion (k1 about -0.1: about 8 px at the image corners), slightly different per camera,
#   as a real calibrated pair would be.
image_size: [768, 576]
cameras:
- name: left
  K:
  - [1100.0, 0.0, 386.7]
  - [0.0, 1097.8, 285.4]
  - [0.0, 0.0, 1.0]
  dist: [-0.1, 0.06, 0.0004, -0.0003, 0.0]
  R:
  - [0.7071067811865476, -0.7071067811865475, 0.0]
  - [-0.5416752204197018, -0.541675220419702, -0.6427876096865394]
  - [0.45451947767204365, 0.45451947767204376, -0.7660444431189781]
  t: [0.0, 0.5785088487178852, 3.4894399988070806]
- name: right
  K:
  - [1104.5, 0.0, 381.9]
  - [0.0, 1102.6, 290.2]
  - [0.0, 0.0, 1.0]
  dist: [-0.11, 0.07, -0.0002, 0.0005, 0.0]
  R:
  - [0.7071067811865475, 0.7071067811865476, 0.0]
  - [0.541675220419702, -0.5416752204197018, -0.6427876096865394]
  - [-0.45451947767204376, 0.45451947767204365, -0.7660444431189781]
  t: [0.0, 0.5785088487178854, 3.4894399988070806]
