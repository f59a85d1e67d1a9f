"""What the host, firmware_sim and calibration share and nothing else: the two kinds of
failure (errors), validated file reading and atomic writing (files), opening a CAN bus
(canbus) and the command-line dispatcher (cli). It imports none of the project's packages."""
