"""The two kinds of failure every command reports: bad input (exit 2) and a failed job (exit 1).

Messages are one line and name the file, field or frame at fault, so the CLI can print
them as they are, without a traceback.
"""


class StewartError(Exception):
    """Base of the errors the command-line tools turn into a one-line message."""

    exit_status = 1


class InputError(StewartError):
    """A file, field, option or frame given by the user is wrong (exit status 2)."""

    exit_status = 2


class JobError(StewartError):
    """The job itself failed: no convergence, a fault on the bus, a lost camera (exit status 1)."""

    exit_status = 1
