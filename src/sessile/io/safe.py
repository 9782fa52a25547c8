"""Output safety shared by every command: the output-path policy, atomic writes and writer locks.

- :func:`check_output`: an output path is refused when it is a folder, a special file
  (``/dev/null``, a FIFO, a socket, a device), equal to one of the inputs, in a folder that
  does not exist, or an existing file and ``overwrite`` is False.
- :func:`atomic_path`: write a file under a temporary name in the same folder and rename it
  over the target (``os.replace``, atomic on POSIX) only once it is complete; a crash leaves
  the old file (or nothing) at the target, never a half-written one.
- :class:`WriterLock`: an exclusive ``flock`` on a sidecar ``<name>.lock`` next to the output,
  held while a writer is open, so that a second writer of the same file is refused with one
  line. The kernel drops the lock when its process dies (even by SIGKILL), so a stale
  ``.lock`` file left by a killed run blocks nothing; a clean close deletes it.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import stat
from pathlib import Path

from ..errors import InputError

__all__ = ["check_output", "check_output_folder", "atomic_path", "same_file", "WriterLock", "lock_path",
           "temp_name"]

log = logging.getLogger(__name__)


def _describe_special(mode: int) -> str | None:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if not stat.S_ISREG(mode):
        return "not a regular file"
    return None


def same_file(a, b) -> bool:
    """True when paths ``a`` and ``b`` name the same existing file (hard and symbolic links included)."""
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_output(path, *, overwrite: bool = False, inputs=(), what: str = "--out") -> Path:
    """Check that ``path`` may be written as a file; returns it as a Path.

    Raises :class:`InputError` (one line naming ``what`` and the path) when the path is empty,
    a folder or a special file, in a folder that does not exist, the same file as one of
    ``inputs``, or an existing file while ``overwrite`` is False.
    """
    text = os.fspath(path) if path is not None else ""
    if not str(text).strip():
        raise InputError(f"{what}: empty path; give a file name")
    path = Path(path)
    for source in inputs:
        if source is not None and same_file(path, source):
            raise InputError(f"{what}: {path} is the input file {source}; choose another output path")
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise InputError(f"{what}: {path}: cannot be checked ({exc.strerror})") from None
    if mode is not None:
        special = _describe_special(mode)
        if special is not None:
            raise InputError(f"{what}: {path} is {special}; give a regular file path")
        if not overwrite:
            raise InputError(f"{what}: {path} already exists; give --overwrite to replace it")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{what}: folder {parent} does not exist")
    return path


def check_output_folder(path, *, what: str = "--out") -> Path:
    """Check that ``path`` may be used as an output folder (missing, or an existing folder)."""
    text = os.fspath(path) if path is not None else ""
    if not str(text).strip():
        raise InputError(f"{what}: empty path; give a folder name")
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        parent = path.parent if str(path.parent) else Path(".")
        if not parent.is_dir():
            raise InputError(f"{what}: folder {parent} does not exist") from None
        return path
    if not stat.S_ISDIR(mode):
        raise InputError(f"{what}: {path} exists and is not a folder")
    return path


def temp_name(path, keep_suffix: bool = False) -> Path:
    """A temporary name for ``path`` in the same folder (hidden, with the writer's pid);
    ``keep_suffix`` keeps the suffix last, for writers that choose the format by it."""
    path = Path(path)
    if keep_suffix:
        return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


@contextlib.contextmanager
def atomic_path(path, keep_suffix: bool = False):
    """Yield a temporary path next to ``path``; when the block ends without an error, rename
    it over ``path`` (the old file, if any, stays intact until then). On an error the
    temporary file is deleted and ``path`` is left as it was."""
    path = Path(path)
    tmp = temp_name(path, keep_suffix)
    try:
        yield tmp
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    try:
        if tmp.exists():
            with open(tmp, "rb") as fh:  # the data reaches the disk before the name does
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def lock_path(path) -> Path:
    """The sidecar lock file of output ``path``: ``<real folder>/<name>.lock``."""
    path = Path(path)
    folder = path.parent.resolve() if str(path.parent) else Path(".").resolve()
    return folder / f"{path.name}.lock"


class WriterLock:
    """An exclusive, non-blocking lock on the output ``path`` (a ``flock`` on ``<path>.lock``).

    ``WriterLock(path).acquire()`` raises :class:`InputError` naming the file when another
    process (or another writer in this one) holds it. :meth:`release` deletes the lock file
    and drops the lock; the kernel drops it too when the process dies.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.lock_file = lock_path(self.path)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> "WriterLock":
        if self._fd is not None:
            return self
        for _ in range(20):  # retry if the lock file was deleted under us by a releasing writer
            try:
                fd = os.open(self.lock_file, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
                    # a read-only folder: the output cannot be written anyway; let the writer say so
                    log.debug("cannot create lock file %s: %s", self.lock_file, exc)
                    return self
                raise
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_pid(fd)
                os.close(fd)
                who = f" (pid {holder})" if holder else ""
                raise InputError(f"{self.path}: is being written by another sessile process{who}; "
                                 "wait for it to finish or choose another output path") from None
            except OSError as exc:  # a file system without flock support
                os.close(fd)
                log.debug("cannot lock %s: %s", self.lock_file, exc)
                return self
            try:
                same = os.fstat(fd).st_ino == os.stat(self.lock_file).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            self._fd = fd
            return self
        raise InputError(f"{self.path}: could not take the writer lock {self.lock_file}")

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            self.lock_file.unlink()
        with contextlib.suppress(OSError):
            os.close(fd)

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()

    def __del__(self):  # pragma: no cover - a writer that was never closed
        self.release()


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode().strip()
        return int(text) if text else None
    except (OSError, ValueError):
        return None
