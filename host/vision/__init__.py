"""Stereo vision: the cameras model, marker detection, stereo matching, pose fitting, the
pose meter, camera sources and the feeds that run vision beside the control loop."""
