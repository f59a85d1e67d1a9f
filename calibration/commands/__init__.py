"""The `stewart-calib` sub-commands, one module each (NAME, register(sub))."""

from calibration.commands import board, bundle, collect, evaluate, geometry, register, render_board, stereo

COMMANDS = (board, render_board, stereo, register, collect, geometry, bundle, evaluate)
