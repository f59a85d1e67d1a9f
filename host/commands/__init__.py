"""The sub-commands of `stewart-host`, one module each: NAME, register(subparsers) which
adds the parser and sets `handler`."""

from host.commands import fk, ik, measure, plot, run, sim

COMMANDS = (run, sim, ik, fk, measure, plot)
