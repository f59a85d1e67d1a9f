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
    record,
    run,
    serve,
    sim,
    stop,
    wave,
    where,
)

COMMANDS = (run, sim, serve, where, move, wave, record, stop, enable, limits, ik, fk, measure, plot)
