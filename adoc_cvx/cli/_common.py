"""What every part of the command line shares: exit codes, the program name, the methods,
the usage error, how an error is printed, and the garbage collector paused while the
package loads."""

from __future__ import annotations

import contextlib
import gc
import sys
from collections.abc import Iterator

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


@contextlib.contextmanager
def collection_paused() -> Iterator[None]:
    """No garbage collection inside; then every object alive is frozen (left out of later
    collections, and so not written to by a collection in a process forked later) and the
    collector is on again. Around the package's imports and the configuration's reading:
    they create about a million objects that live as long as the process, which no
    collection could free (docs/decisions.md, "no garbage collection during the command's
    imports"). Nested, the outermost turns it back on."""
    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.enable()
