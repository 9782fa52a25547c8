"""The study folder as a content-addressed store of task results.

Each task result lives under ``DIR/tasks/<kind>/`` and is named by the task's key: a
hash of everything that determines it (its kind, its parameters, the keys of the tasks
it reads, and the package version). A result is one or more payload files and a
``<key>.json`` record written **last**, each by writing a temporary file in the same
folder and renaming it (``os.replace`` is atomic on POSIX). So a result is either
complete or absent: a task killed at any moment leaves only a ``*.tmp-*`` file, which
the next run removes.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import pickle
import tempfile
from pathlib import Path

from .. import __version__
from ..errors import InputError

__all__ = ["task_key", "Store", "atomic_write_bytes", "atomic_write_text", "atomic_path"]


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def task_key(kind: str, params: dict) -> str:
    """The key of a task: 20 hex digits of blake2b over kind, params and the package version."""
    text = _canonical({"kind": kind, "params": params, "version": __version__})
    return hashlib.blake2b(text.encode(), digest_size=10).hexdigest()


@contextlib.contextmanager
def atomic_path(path: Path, *, create: bool = True):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    ``create=False`` yields a fresh name that does not exist yet (for writers that
    refuse an existing file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.tmp-", dir=path.parent)
    os.close(fd)
    if not create:
        os.unlink(tmp)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


class Store:
    """Task results under ``root/tasks``; see the module docstring."""

    def __init__(self, root):
        self.root = Path(root)
        self.tasks = self.root / "tasks"

    def record_path(self, kind: str, key: str) -> Path:
        return self.tasks / kind / f"{key}.json"

    def payload_path(self, kind: str, key: str, suffix: str) -> Path:
        return self.tasks / kind / f"{key}{suffix}"

    def done(self, kind: str, key: str) -> bool:
        return self.record_path(kind, key).is_file()

    def record(self, kind: str, key: str) -> dict:
        return json.loads(self.record_path(kind, key).read_text())

    def write_record(self, kind: str, key: str, record: dict) -> None:
        atomic_write_text(self.record_path(kind, key), _canonical(record))

    def write_pickle(self, kind: str, key: str, obj) -> Path:
        path = self.payload_path(kind, key, ".pkl")
        atomic_write_bytes(path, pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))
        return path

    def read_pickle(self, kind: str, key: str):
        with open(self.payload_path(kind, key, ".pkl"), "rb") as fh:
            return pickle.load(fh)

    def clean_temporaries(self) -> int:
        """Remove the ``.*.tmp-*`` leftovers of killed tasks; returns how many."""
        n = 0
        if self.tasks.is_dir():
            for p in self.tasks.rglob(".*.tmp-*"):
                with contextlib.suppress(OSError):
                    p.unlink()
                    n += 1
        return n

    @contextlib.contextmanager
    def lock(self):
        """Hold an exclusive lock on the study folder (one driver at a time)."""
        self.root.mkdir(parents=True, exist_ok=True)
        fh = open(self.root / ".lock", "a")
        try:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise InputError(f"{self.root}: another sessile study is running in this folder") from None
            yield
        finally:
            fh.close()
