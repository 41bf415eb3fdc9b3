"""The one atomic writer of the package: result files, tables, figures and benchmark JSON.

Every write goes to a temporary file beside its target (same directory, hence same file
system), is flushed and :func:`os.fsync`-ed, gets the usual file mode (``0o666`` less the
umask; :func:`tempfile.mkstemp` creates ``0o600``) and is then moved over the target with
:func:`os.replace`; on POSIX the directory is fsync-ed after the rename so that the new
name survives a crash too. Any exception before the rename, ``KeyboardInterrupt``
included, removes the temporary file and leaves the target as it was: a reader sees the
old file or the new one, never a truncated one.

==========================  ====================================================
function                    writes
==========================  ====================================================
:func:`atomic_write`        through a file object (``with ... as handle``)
:func:`atomic_save`         through a callback given the temporary file's name
                            (``Figure.savefig``, Pillow's GIF writer)
:func:`atomic_write_json`   a JSON document
:func:`atomic_write_files`  several files of one directory, all or none
==========================  ====================================================

Temporary files are named ``.<target name>.<random>.tmp``; :func:`atomic_save` ends them
in the target's own suffix instead (``.fig.png.<random>.png``) because the libraries it
serves infer the format from it.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "atomic_save", "atomic_write_json", "atomic_write_files"]

_TEMP_SUFFIX = ".tmp"
# fsync of a directory is refused by some file systems; that only means it is not needed there
_DIR_FSYNC_UNSUPPORTED = (errno.EINVAL, errno.ENOTSUP, errno.EBADF, errno.EACCES)


def _file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _new_temp(target: Path, suffix: str) -> tuple[int, str]:
    """An open descriptor and the name of a fresh temporary file beside ``target``."""
    target.parent.mkdir(parents=True, exist_ok=True)
    return tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=suffix)


def _discard(tmp: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)


def _sync(fd: int, tmp: str) -> None:
    """Push the temporary file's content to disk and give it the usual mode."""
    os.fsync(fd)
    os.chmod(tmp, _file_mode())


def _sync_directory(directory: Path) -> None:
    """Make the renames in ``directory`` durable (POSIX only; a no-op elsewhere)."""
    if os.name != "posix":
        return
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in _DIR_FSYNC_UNSUPPORTED:
            raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb") -> Iterator[Any]:
    """Open a temporary file beside ``path``; on success move it onto ``path``.

    Parameters
    ----------
    path : path
        The file to (re)write; missing parent directories are created.
    mode : str
        ``"wb"`` or ``"w"`` (UTF-8 text).

    On any exception (also ``KeyboardInterrupt``) the temporary file is removed and
    ``path`` is left untouched.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    target = Path(path)
    fd, tmp = _new_temp(target, _TEMP_SUFFIX)
    try:
        kwargs = {"encoding": "utf-8"} if mode == "w" else {}
        with os.fdopen(fd, mode, **kwargs) as handle:
            yield handle
            handle.flush()
            _sync(handle.fileno(), tmp)
        os.replace(tmp, target)
    except BaseException:
        _discard(tmp)
        raise
    _sync_directory(target.parent)


def atomic_save(path: str | os.PathLike, save: Callable[[str], None]) -> Path:
    """Call ``save(tmp)`` to write a temporary file beside ``path``, then move it onto ``path``.

    For writers that take a file name rather than a file object (``Figure.savefig``,
    :class:`matplotlib.animation.PillowWriter`). The temporary name ends in ``path``'s
    suffix, so a writer that infers the format from it sees the right one.

    Parameters
    ----------
    path : path
        The file to (re)write; missing parent directories are created.
    save : callable
        ``save(tmp)`` writes the whole file to the name ``tmp`` (and closes it).

    Returns
    -------
    Path
        ``path``. On any exception (also ``KeyboardInterrupt``) inside ``save`` or later,
        the temporary file is removed and ``path`` is left untouched.
    """
    target = Path(path)
    fd, tmp = _new_temp(target, target.suffix)
    os.close(fd)
    try:
        save(tmp)
        fd = os.open(tmp, os.O_RDWR)
        try:
            _sync(fd, tmp)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        _discard(tmp)
        raise
    _sync_directory(target.parent)
    return target


def atomic_write_json(
    path: str | os.PathLike, payload: Any, *, default: Callable[[Any], Any] | None = None
) -> Path:
    """Write ``payload`` as indented JSON (UTF-8, final newline) with :func:`atomic_write`.

    Parameters
    ----------
    path : path
    payload : object
        Anything :func:`json.dumps` takes.
    default : callable, optional
        Passed to :func:`json.dumps` for objects it cannot serialise (e.g. ``float`` for
        numpy scalars).

    Returns
    -------
    Path
        ``path``.
    """
    text = json.dumps(payload, indent=2, default=default) + "\n"  # serialise before opening
    with atomic_write(path, "w") as handle:
        handle.write(text)
    return Path(path)


def atomic_write_files(
    out_dir: str | os.PathLike, files: Mapping[str, bytes], *, last: str | None = None
) -> dict[str, Path]:
    """Write several files of one directory, all or none.

    Every file is first written to a temporary file in ``out_dir`` (and fsync-ed); only
    when all are written are they renamed into place. ``last`` is renamed after the
    others and an existing ``last`` is removed before the first rename, so that its
    presence marks a complete set; on POSIX the directory is fsync-ed after that removal,
    after the other renames and after the last one, so that this order also holds after a
    crash. On a failure before the renames no target is touched and no temporary file is
    left.

    Parameters
    ----------
    out_dir : path
        Created if missing.
    files : mapping of str to bytes
        File name (inside ``out_dir``) → content.
    last : str, optional
        The file whose presence marks a complete set.

    Returns
    -------
    dict
        File name → path written, in the order of the renames.
    """
    out = Path(out_dir)
    if last is not None and last not in files:
        raise ValueError(f"last={last!r} is not one of the files {sorted(files)}")
    order = [name for name in files if name != last] + ([last] if last is not None else [])
    staged: list[tuple[str, Path]] = []
    try:
        for name in order:  # a handful of files
            fd, tmp = _new_temp(out / name, _TEMP_SUFFIX)
            staged.append((tmp, out / name))
            with os.fdopen(fd, "wb") as handle:
                handle.write(files[name])
                handle.flush()
                _sync(handle.fileno(), tmp)
        if last is not None:
            with contextlib.suppress(FileNotFoundError):
                (out / last).unlink()
            _sync_directory(out)
            *first, final = staged
        else:
            first, final = staged, None
        for tmp, target in first:
            os.replace(tmp, target)
        if final is not None:
            _sync_directory(out)
            os.replace(*final)
    except BaseException:
        for tmp, _ in staged:
            _discard(tmp)
        raise
    if staged:
        _sync_directory(out)
    return {name: out / name for name in order}
