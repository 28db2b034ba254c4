"""Writing output files so that a killed process leaves no truncated one.

Every file the package writes (run folders, reports, tuning outputs, benchmark reports) goes through
:func:`write_atomic`: the data is written to a hidden temporary file in the target's folder
(``.NAME.tmp-PID-XXXXXXXX``), flushed to disk, given the usual mode (``0o666`` less the umask) and
renamed onto the target, so a reader sees the old file or the new one, never half of one; then the
folder is flushed too, so that the rename itself survives a power loss. A write that
fails removes its temporary file and names the target in its error; a killed writer's temporary file
is removed by the next process that holds the folder (:func:`remove_temporaries`).
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def write_atomic(path: str | os.PathLike[str], data: str | bytes | Callable[[Path], object]) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    :param data: text (written as UTF-8), bytes, or a function that writes the file at the path it is
        given (a pandas or matplotlib writer).
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.tmp-{os.getpid()}-")
    tmp = Path(name)
    try:
        with os.fdopen(fd, "wb") as f:
            if not callable(data):
                f.write(data.encode("utf-8") if isinstance(data, str) else data)
        if callable(data):
            data(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException as err:
        tmp.unlink(missing_ok=True)  # a failed write leaves nothing half-written behind
        raise named_error(err, path) from None
    sync_folder(path.parent)


def sync_folder(folder: Path) -> None:
    """Flush ``folder``'s entries to disk (a rename is durable only once its folder is); a file system that
    cannot sync a folder is left as it is."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # pragma: no cover - a folder that cannot be opened for reading
        return
    try:
        os.fsync(fd)
    except OSError as err:  # EINVAL: a file system without folder syncs
        if err.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise named_error(err, folder) from None
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def named_error(err: BaseException, path: Path) -> BaseException:
    """``err``, or for an OS error that names no file (a failed write), the same error naming ``path``."""
    if isinstance(err, OSError) and err.filename is None and err.errno is not None:
        return type(err)(err.errno, err.strerror, str(path))
    return err


def is_temporary(path: Path) -> bool:
    """A writer's temporary file: ``.NAME.tmp-...`` (and ``.NAME.XXXX.tmp``, which earlier versions wrote)."""
    return path.name.startswith(".") and (".tmp-" in path.name or path.name.endswith(".tmp"))


def remove_temporaries(folder: Path) -> list[Path]:
    """Delete the temporary files killed writers left in ``folder`` (not below it); returns them.

    Call it only while holding the folder's lock, when no writer can be working.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    stale = [p for p in folder.iterdir() if is_temporary(p) and p.is_file()]
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


#: errors of a run that every other run would hit too (the output folder cannot take files): a grid
#: stops at the first of them instead of failing run after run.
OUTPUT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG})


def is_output_error(err: BaseException) -> bool:
    """Whether ``err`` says the output folder cannot take files (disk full, read-only, no permission)."""
    return isinstance(err, OSError) and err.errno in OUTPUT_ERRNOS
