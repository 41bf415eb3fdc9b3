"""Command-line interface: ``adoc-cvx``.

A thin layer over the package's Python API (:mod:`adoc_cvx.api`)::

    adoc-cvx run CONFIG [--method M] [--solver S] [--robots N] [--seed K] [--out DIR]
    adoc-cvx compare CONFIG [--methods M ...] [--out DIR]
    adoc-cvx scenarios [--family F [--seed K] [--param NAME=VALUE ...] [--set KEY=VALUE ...]
                       [--out FILE]]
    adoc-cvx bench solvers [--quick] [--json PATH] [--repeats R]
    adoc-cvx sweep SWEEP.yaml [--scheduler ADDRESS] [--workers N] [--out DIR] [--resume]
    adoc-cvx report DIR [--no-figures]

``CONFIG`` is a YAML file or a built-in scenario name (``adoc-cvx scenarios`` lists them).
``run`` and ``compare`` also take ``--set KEY=VALUE``: ``--set planner.feedback=measured``
sets one key of the configuration by its dotted path (repeatable; the value is read as
YAML; validated like the file, an unknown key is a configuration error); ``--method``,
``--solver``, ``--robots``, ``--seed`` and ``--out`` are applied after it.
``sweep`` runs a sweep file's cells on Dask (see :mod:`adoc_cvx.sweep`): exit code 0 when
every cell ran to its end (success or not), 1 when a cell raised, 130 when interrupted (the
finished rows are kept; ``--resume`` continues). ``report`` summarises a sweep directory.

Exit codes
----------
=====  ==================================================================================
0      the run succeeded (``compare``: every method ran to its end, success or not)
1      the run ended without success (goal unreachable, step budget used up, solver
       failure; ``compare``: a method ended ``unreachable`` or ``solver_failed``), or an
       unexpected error (one line; ``--verbose`` adds the traceback)
2      usage or configuration error: unknown option, scenario, method or solver, missing
       or malformed YAML, unknown key, ``--robots 0``, a negative seed, an output path
       that is a file ...; nothing is run
130    interrupted (Ctrl-C); what was recorded is written with ``"status": "interrupted"``
=====  ==================================================================================

Every error is one message on stderr, never a traceback. Log records of the package (e.g.
the planner's warnings) and Python warnings raised during a command go to stderr one line
each, ``adoc-cvx: warning: ...``, through :mod:`logging`; they are written above the
progress bar, which is shown on an interactive stderr only. ``--quiet`` hides the bar and
the warnings (errors are still shown); ``--verbose`` adds informational records, ``-vv``
debug records. The handler, levels and warning hook are installed for the duration of one
:func:`main` call and restored afterwards, so calling :func:`main` in-process (tests,
notebooks) leaves the logging configuration as it was.

Decisions (docs/decisions.md, "io, api and CLI"):

* exit codes and error reporting
* Ctrl-C keeps what was recorded
* logging through one handler
"""

from __future__ import annotations

import sys
import traceback
from collections.abc import Sequence

from adoc_cvx.cli._common import (
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    METHODS,
    UsageError,
    collection_paused,
    print_error,
)
from adoc_cvx.cli._output import cli_logging, log_level
from adoc_cvx.cli._parser import build_parser
from adoc_cvx.exceptions import ConfigError

__all__ = [
    "main",
    "build_parser",
    "METHODS",
    "EXIT_OK",
    "EXIT_FAILURE",
    "EXIT_USAGE",
    "EXIT_INTERRUPTED",
]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``adoc-cvx`` console script; returns the exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0, 1, 2 or 130 (see the module docstring).
    """
    parser = build_parser()
    try:
        with collection_paused():  # ``--set`` loads the configuration's modules
            args = parser.parse_args(argv)
    except UsageError as exc:
        print_error(f"error: {exc}")
        return EXIT_USAGE
    except SystemExit as exc:  # --help and --version print and exit 0
        return int(exc.code or 0)
    verbose = int(getattr(args, "verbose", 0) or 0)
    args.quiet = bool(getattr(args, "quiet", False))
    args.verbose = verbose
    if args.quiet and verbose:
        print_error("error: --quiet and --verbose exclude each other (see 'adoc-cvx --help')")
        return EXIT_USAGE
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    with cli_logging(log_level(verbose, args.quiet)):
        try:
            return int(handler(args))
        except UsageError as exc:
            print_error(f"error: {exc}")
            return EXIT_USAGE
        except ConfigError as exc:
            print_error(f"configuration error: {exc}")
            return EXIT_USAGE
        except KeyboardInterrupt:
            print_error("interrupted")
            return EXIT_INTERRUPTED
        except OSError as exc:
            where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
            print_error(f"error: {exc.strerror or exc}{where}")
            if verbose:
                traceback.print_exc(file=sys.stderr)
            return EXIT_FAILURE
        except Exception as exc:  # the last line of defence: one line, no traceback
            hint = "" if verbose else " (run with --verbose for the traceback)"
            print_error(f"error: {type(exc).__name__}: {exc}{hint}")
            if verbose:
                traceback.print_exc(file=sys.stderr)
            return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
