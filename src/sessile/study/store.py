"""The study folder as a content-addressed store of task results.

Each task result lives under ``DIR/tasks/<kind>/`` and is named by the task's key: a
hash of everything that determines it (its kind, its parameters, the keys of the tasks
it reads, and the package version). A result is one or more payload files and a
``<key>.json`` record written **last**, each by writing a temporary file in the same
folder and renaming it (``os.replace`` is atomic on POSIX). So a result is either
complete or absent: a task killed at any moment leaves only a ``*.tmp-*`` file, which
the next run removes.

A record lists the size and blake2b hash of each of its payload files
(``"payloads": {suffix: {"size", "blake2b"}}``). A stored result is reused only when its
record parses, names its key, and every payload still has that size and hash
(:meth:`Store.verify`); a result damaged or deleted since (a truncated trajectory, a
removed pickle, an edited record) is reported once and computed again.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import os
import pickle
import tempfile
from pathlib import Path

from .. import __version__
from ..errors import InputError

__all__ = ["task_key", "Store", "atomic_write_bytes", "atomic_write_text", "atomic_path", "file_stamp",
           "stamp_problem"]

log = logging.getLogger(__name__)

#: Payload suffixes each task kind writes; a record that lists no payloads (written before
#: records carried their hashes) is checked by loading these instead.
PAYLOADS = {"grow": (".h5",), "analyse": (".pkl",), "real": (".h5", ".pkl")}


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


def file_stamp(path) -> dict:
    """{"size": bytes, "blake2b": 32 hex digits} of the file at ``path``."""
    h = hashlib.blake2b(digest_size=16)
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return {"size": size, "blake2b": h.hexdigest()}


def stamp_problem(path, stamp) -> str | None:
    """Why the file at ``path`` is not the one ``stamp`` (of :func:`file_stamp`) describes,
    or None when it is: "missing", "its size changed (A -> B bytes)" or "its content changed"."""
    path = Path(path)
    if not isinstance(stamp, dict) or not isinstance(stamp.get("size"), int) or not isinstance(
            stamp.get("blake2b"), str):
        return "its recorded size and hash are unreadable"
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        return "missing"
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if size != stamp["size"]:
        return f"its size changed ({stamp['size']} -> {size} bytes)"
    try:
        digest = file_stamp(path)["blake2b"]
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if digest != stamp["blake2b"]:
        return "its content changed"
    return None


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
        """True when the result of task ``key`` is stored and intact (:meth:`verify`); a
        damaged one is logged, naming the file, and counts as not done (it is recomputed)."""
        if not self.record_path(kind, key).is_file():
            return False
        problem = self.verify(kind, key)
        if problem is not None:
            log.warning("%s; computing it again", problem)
            return False
        return True

    def verify(self, kind: str, key: str) -> str | None:
        """None when the stored result of task ``key`` is complete and unchanged since it was
        written, else one line naming the damaged file: the record must be a JSON object with
        this key, and each payload it lists must keep its size and hash (a record without
        payload hashes: each payload of :data:`PAYLOADS` must load)."""
        path = self.record_path(kind, key)
        name = str(path)
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            return f"{name}: missing"
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            return f"{name}: not a readable task record ({type(exc).__name__})"
        if not isinstance(record, dict) or record.get("key") != key:
            return f"{name}: not the record of task {key}"
        payloads = record.get("payloads")
        if payloads is None:
            return self._load_problem(kind, key)
        if not isinstance(payloads, dict) or not set(PAYLOADS.get(kind, ())) <= set(payloads):
            return f"{name}: lists the wrong payload files"
        for suffix, stamp in payloads.items():
            payload = self.payload_path(kind, key, suffix)
            problem = stamp_problem(payload, stamp)
            if problem is not None:
                return f"{payload}: {problem} since its task wrote it"
        return None

    def _load_problem(self, kind: str, key: str) -> str | None:
        for suffix in PAYLOADS.get(kind, ()):
            path = self.payload_path(kind, key, suffix)
            try:
                if suffix == ".pkl":
                    with open(path, "rb") as fh:
                        pickle.load(fh)
                else:
                    import h5py

                    with h5py.File(path, "r"):
                        pass
            except FileNotFoundError:
                return f"{path}: missing"
            except Exception as exc:  # any failure to load means the payload cannot be used
                return f"{path}: cannot be loaded ({type(exc).__name__})"
        return None

    def record(self, kind: str, key: str) -> dict:
        return json.loads(self.record_path(kind, key).read_text())

    def write_record(self, kind: str, key: str, record: dict) -> None:
        """Write the record of task ``key`` (last, after its payloads), with the size and hash
        of every payload file ``<key>.*`` beside it."""
        folder = self.tasks / kind
        payloads = {p.name[len(key):]: file_stamp(p) for p in sorted(folder.glob(f"{key}.*"))
                    if p.suffix != ".json"}
        atomic_write_text(self.record_path(kind, key), _canonical({**record, "payloads": payloads}))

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
