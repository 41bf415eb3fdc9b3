"""What a command prints: log records and warnings one line each on stderr, progress bars."""

from __future__ import annotations

import contextlib
import logging
import sys
import warnings
from collections.abc import Iterator

from adoc_cvx.cli._common import LOGGER_NAME, PROG


class _OneLineFormatter(logging.Formatter):
    """``adoc-cvx: warning: message`` with any line breaks of the message folded."""

    def format(self, record: logging.LogRecord) -> str:
        message = " ".join(line.strip() for line in record.getMessage().splitlines())
        return f"{PROG}: {record.levelname.lower()}: {message}"


class _StderrHandler(logging.Handler):
    """Writes to the *current* ``sys.stderr`` through ``tqdm.write`` (above any bar)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            line = self.format(record)
            from tqdm import tqdm

            tqdm.write(line, file=sys.stderr)
        except Exception:  # pragma: no cover - logging must never raise
            self.handleError(record)


def log_level(verbose: int, quiet: bool) -> int:
    if quiet:
        return logging.ERROR
    if verbose >= 2:
        return logging.DEBUG
    if verbose == 1:
        return logging.INFO
    return logging.WARNING


@contextlib.contextmanager
def cli_logging(level: int) -> Iterator[logging.Logger]:
    """Route the package's log records and Python warnings to stderr for one command."""
    logger = logging.getLogger(LOGGER_NAME)
    saved = (logger.level, logger.propagate, list(logger.handlers))
    handler = _StderrHandler()
    handler.setFormatter(_OneLineFormatter())
    logger.handlers = [handler]
    logger.setLevel(level)
    logger.propagate = False

    def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
        logger.warning("%s: %s", category.__name__, message)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show_warning
            yield logger
    finally:
        logger.setLevel(saved[0])
        logger.propagate = saved[1]
        logger.handlers = saved[2]


# --- helpers -----------------------------------------------------------------------------


def progress_bar(total: int, *, label: str, quiet: bool):
    """A tqdm bar on stderr (hidden when quiet or stderr is not a terminal) and the
    callback that feeds it; ``(None, None)`` when quiet."""
    if quiet:
        return None, None
    from tqdm import tqdm

    bar = tqdm(
        total=total,
        desc=label,
        unit="step",
        file=sys.stderr,
        dynamic_ncols=True,
        disable=None,  # off when stderr is not a TTY
        leave=False,
    )

    def callback(info) -> None:
        bar.update(info.step - bar.n)
        bar.set_postfix(
            arrived=f"{info.arrived_fraction:.0%}",
            replans=info.replans,
            ms_per_step=f"{1e3 * info.step_time_s:.0f}",
            refresh=False,
        )

    return bar, callback
