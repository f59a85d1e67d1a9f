"""The `stewart-calib` sub-commands, one module each (NAME, register(sub))."""

from calibration.commands import board, bundle, collect, geometry, register, stereo

COMMANDS = (board, stereo, register, collect, geometry, bundle)
