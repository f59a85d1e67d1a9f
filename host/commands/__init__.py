"""The sub-commands of `stewart-host`, one module each: NAME, register(subparsers) which
adds the parser and sets `handler`."""

from host.commands import (
    enable,
    fk,
    ik,
    limits,
    measure,
    move,
    plot,
    run,
    serve,
    sim,
    stop,
    where,
)

COMMANDS = (run, sim, serve, where, move, stop, enable, limits, ik, fk, measure, plot)
