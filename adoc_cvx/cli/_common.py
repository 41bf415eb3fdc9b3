"""What every part of the command line shares: exit codes, the program name, the methods,
the usage error and how an error is printed."""

from __future__ import annotations

import sys

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

#: The methods the CLI accepts (checked against :func:`adoc_cvx.sim.method_names` in the
#: tests; kept literal so that ``--help`` does not import the simulator).
METHODS: tuple[str, ...] = ("adoc", "pdf-apf", "sapf", "spp")

PROG = "adoc-cvx"
LOGGER_NAME = "adoc_cvx"


class UsageError(Exception):
    """A bad command line: reported in one line, exit code 2."""


def print_error(message: str) -> None:
    print(f"{PROG}: {message}", file=sys.stderr)
