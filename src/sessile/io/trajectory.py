"""HDF5 trajectory: an append-only, crash-safe record of a colony run.

Layout (see ``docs/file-format.md``): per-cell arrays of all frames are concatenated
row-wise in ``/cells/<field>`` (and ``/extra/<name>``); frame ``k`` owns rows
``cell_offset[k] : cell_offset[k] + n[k]``. ``/frames/<field>`` is the per-frame index and
``/frames/committed[0]`` the number of complete frames. Only data below the committed
counts is valid; anything beyond is a partial write and is ignored.

Crash safety comes from HDF5 SWMR (single writer, multiple readers): every dataset is
created before SWMR mode is switched on, after which the writer only resizes and writes
existing datasets, and the HDF5 library orders its metadata flushes so that the file on
disk is always consistent. A frame is written, flushed, and only then committed by writing
the counter (and flushing again). A file being created or rewritten lives at
``<path>.partial`` until SWMR mode is on, so a kill never leaves a half-made file at
``<path>``.
"""
from __future__ import annotations

import contextlib
import ctypes
import datetime
import errno
import functools
import json
import logging
import os
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..colony import Colony
from ..checks import check_magnitudes
from ..errors import InputError, OutputError
from .safe import WriterLock, check_output

__all__ = ["TrajectoryWriter", "Trajectory", "write_colony", "read_colony", "FORMAT_NAME", "FORMAT_VERSION"]

log = logging.getLogger(__name__)

FORMAT_NAME = "sessile-trajectory"
#: 2 added the exits table (``/exits/id``, ``/exits/exit_time``) and ``/frames/exit_rows``;
#: version 1 files (no exits) are still read, and resumed as version 2.
#: 3 added 3D runs (``dim = 3``): the frames' extras hold the unit quaternion ``q`` (N, 4),
#: scalar first, where 2D holds ``theta``, and ``force``/``torque`` (N, 3); omega is (N, 3).
#: The layout is that of version 2, so 2D files are still written as version 2 (readable by
#: an older sessile) and only 3D files carry version 3 (which an older sessile refuses).
FORMAT_VERSION = 3
#: The version a 2D file is written with (see :data:`FORMAT_VERSION`).
FORMAT_VERSION_2D = 2

# (name, dtype, trailing shape as a function of dim)
_CELL_FIELDS = (
    ("id", "i8", lambda d: ()), ("parent", "i8", lambda d: ()), ("x", "f8", lambda d: (d,)),
    ("u", "f8", lambda d: (d,)), ("length", "f8", lambda d: ()), ("l_split", "f8", lambda d: ()),
    ("v", "f8", lambda d: (d,)), ("omega", "f8", lambda d: (1 if d == 2 else 3,)),
    ("birth_time", "f8", lambda d: ()),
)
_FRAME_FIELDS = (("t", "f8"), ("step", "i8"), ("cell_offset", "i8"), ("n", "i8"), ("lineage_rows", "i8"),
                 ("division_rows", "i8"), ("state_offset", "i8"), ("state_size", "i8"), ("exit_rows", "i8"))
_TABLES = {"lineage": (("id", "i8"), ("parent", "i8"), ("birth_time", "f8")),
           "divisions": (("id", "i8"), ("division_time", "f8")),
           "exits": (("id", "i8"), ("exit_time", "f8"))}
#: what format version 1 lacks (a reader of a version-1 file takes them as empty)
_V2_FRAME_FIELDS = ("exit_rows",)
_V2_TABLES = ("exits",)
# table -> the frame field counting its committed rows
_TABLE_ROWS = {"lineage": "lineage_rows", "divisions": "division_rows", "exits": "exit_rows"}
_COPY_BLOCK = 1 << 20  # rows per slice when copying a file on resume


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"state: {type(obj).__name__} is not JSON-serialisable")


def _chunk_rows(dtype, trailing: tuple) -> int:
    row_bytes = np.dtype(dtype).itemsize * int(np.prod(trailing, dtype=np.int64))
    return max(256, (64 * 1024) // max(row_bytes, 1))


def _append(ds: h5py.Dataset, start: int, data: np.ndarray) -> int:
    """Write ``data`` at rows ``start:``, growing (never shrinking) the dataset; returns the new end."""
    end = start + len(data)
    if ds.shape[0] < end:
        ds.resize(end, axis=0)
    if len(data):
        ds[start:end] = data
    return end


#: Bytes reserved on disk before each frame on top of its chunks (HDF5 metadata: chunk
#: indices, object headers); see :meth:`TrajectoryWriter._reserve`.
RESERVE_MARGIN = 256 * 1024


def _open_fd(path) -> int | None:
    """A second descriptor on the file HDF5 writes, for space reservation (None if it fails)."""
    try:
        return os.open(path, os.O_RDWR | os.O_CLOEXEC)
    except OSError:
        return None


#: Metadata read attempts of SWMR readers. A reader retries a metadata block whose checksum
#: fails (the writer may be flushing it), sleeping 1, 2, 4, ... ns in between; HDF5's default of
#: 100 attempts makes a genuinely corrupt file hang "forever", 28 gives up after ~0.3 s.
SWMR_READ_ATTEMPTS = 28


@functools.cache
def _set_read_attempts():
    """``H5Pset_metadata_read_attempts`` of the libhdf5 h5py uses, or None if not found.

    h5py does not wrap this HDF5 call, so it is reached through ctypes in the library
    h5py already loaded (found in /proc/self/maps, Linux only).
    """
    try:
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh if "libhdf5" in line}
        for lib_path in sorted(paths):
            if "_hl" not in Path(lib_path).name:
                func = ctypes.CDLL(lib_path).H5Pset_metadata_read_attempts
                func.argtypes, func.restype = [ctypes.c_int64, ctypes.c_uint], ctypes.c_int
                return func
    except (OSError, AttributeError):
        pass
    return None


def _open_swmr_read(path: Path) -> h5py.File:
    """Open ``path`` read-only in SWMR mode, failing fast on a corrupt file where possible."""
    set_attempts = _set_read_attempts()
    if set_attempts is None:
        return h5py.File(path, "r", libver="latest", swmr=True)
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
    if set_attempts(fapl.id, SWMR_READ_ATTEMPTS) < 0:
        return h5py.File(path, "r", libver="latest", swmr=True)
    return h5py.File(h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ, fapl=fapl))


class TrajectoryWriter:
    """Append frames of a colony run to an HDF5 trajectory, committing each one crash-safely.

    Parameters
    ----------
    path : str or Path
        Output file.
    config_json : str
        The resolved configuration, stored as the ``config_json`` file attribute.
    dim : int
        Spatial dimension, 2 or 3.
    resume : bool
        False: create the file. True: continue an existing sessile trajectory; everything
        after its last complete frame is discarded. The file is rewritten to
        ``<path>.partial`` and atomically renamed, so a kill during the resume leaves the
        original intact.
    attrs : dict, optional
        Extra file attributes (e.g. ``source`` for imported colonies).
    overwrite : bool
        Whether an existing file at ``path`` may be replaced (the command line passes its
        ``--overwrite`` flag; the Python API replaces by default). Either way the old file
        stays untouched until the new one has ``publish_after`` committed frames (or is
        closed), and is then replaced atomically.
    publish_after : int
        Committed frames after which ``<path>.partial`` is renamed to ``path`` (default 1).

    The writer holds an exclusive lock (:class:`~sessile.io.safe.WriterLock`, a ``flock`` on
    ``<path>.lock``) from construction to :meth:`close`; a second writer of the same path
    gets an :class:`InputError` naming the file. Folders, devices, FIFOs and sockets at
    ``path`` are refused.

    The set of ``extra`` arrays is fixed by the first frame written to the file (HDF5 SWMR
    cannot create datasets later); each later frame must give the same names.
    """

    def __init__(self, path, *, config_json: str, dim: int, resume: bool = False, attrs: dict | None = None,
                 overwrite: bool = True, publish_after: int = 1):
        if dim not in (2, 3):
            raise InputError(f"dim: must be 2 or 3, got {dim!r}")
        self.path = Path(path)
        self.dim = int(dim)
        self._file = None
        self._tmp = self.path.with_name(self.path.name + ".partial")
        self._renamed = False
        self._publish_after = max(1, int(publish_after))
        self._failed = False
        self._full = False
        self._fd = None
        if resume:
            if not self.path.exists():
                raise InputError(f"{self.path}: file not found")
        else:
            check_output(self.path, overwrite=overwrite, what="output")
        self._lock = WriterLock(self.path).acquire()
        try:
            self._setup(config_json, resume, attrs)
        except BaseException:
            self._abandon()
            raise

    def _setup(self, config_json: str, resume: bool, attrs: dict | None) -> None:
        self._pending = {name: [] for name in _TABLES}
        self._cursor = {"cells": 0, "lineage": 0, "divisions": 0, "exits": 0, "state": 0}
        self._extra_spec: dict[str, tuple] | None = None
        self.last_frame = -1
        version = FORMAT_VERSION if self.dim == 3 else FORMAT_VERSION_2D
        root_attrs = {"format": FORMAT_NAME, "format_version": version, "sessile_version": __version__,
                      "dim": self.dim, "config_json": str(config_json),
                      "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
        root_attrs.update(attrs or {})
        if resume:
            self._resume(root_attrs)
        else:
            # we hold the lock, so a leftover .partial is the debris of a killed writer
            self._tmp.unlink(missing_ok=True)
            self._file = h5py.File(self._tmp, "w", libver="latest")
            self._file.attrs.update(root_attrs)
        self._fd = _open_fd(self.path if self._renamed else self._tmp)

    def _abandon(self) -> None:
        """Close after a failure in the constructor: drop the unpublished file and the lock."""
        f = self._file
        if f is not None:
            with contextlib.suppress(Exception):
                f.close()
        if not self._renamed:
            with contextlib.suppress(OSError):
                self._tmp.unlink()
        self._fd_close()
        self._lock.release()

    def _publish(self) -> None:
        """Rename ``<path>.partial`` over ``path`` (atomic; the old file, if any, is replaced)."""
        if not self._renamed:
            os.replace(self._tmp, self.path)
            self._renamed = True

    # ------------------------------------------------------------------ setup
    def _create_datasets(self, extra_spec: dict[str, tuple], diameter: float) -> None:
        f = self._file
        f.attrs["diameter"] = float(diameter)
        for name, dtype, trailing in _CELL_FIELDS:
            shp = trailing(self.dim)
            f.create_dataset(f"cells/{name}", shape=(0, *shp), maxshape=(None, *shp), dtype=dtype,
                             chunks=(_chunk_rows(dtype, shp), *shp))
        for name, (dtype, shp) in extra_spec.items():
            f.create_dataset(f"extra/{name}", shape=(0, *shp), maxshape=(None, *shp), dtype=dtype,
                             chunks=(_chunk_rows(dtype, shp), *shp))
        f.require_group("extra")
        for name, dtype in _FRAME_FIELDS:
            f.create_dataset(f"frames/{name}", shape=(0,), maxshape=(None,), dtype=dtype, chunks=(1024,))
        f.create_dataset("frames/committed", data=np.zeros(1, dtype=np.int64))
        for table, cols in _TABLES.items():
            for name, dtype in cols:
                f.create_dataset(f"{table}/{name}", shape=(0,), maxshape=(None,), dtype=dtype, chunks=(4096,))
        f.create_dataset("state/json", shape=(0,), maxshape=(None,), dtype="u1", chunks=(65536,))
        self._extra_spec = dict(extra_spec)
        f.flush()
        f.swmr_mode = True  # from here on: no new objects or attributes, only resize/write

    def _resume(self, root_attrs: dict) -> None:
        with Trajectory(self.path) as old:
            if old.dim != self.dim:
                raise InputError(f"{self.path}: cannot resume a {old.dim}D trajectory with dim={self.dim}")
            keep = {k: v for k, v in old.attrs.items() if k in ("created", "source")}
            n_frames = len(old)
            self._file = h5py.File(self._tmp, "w", libver="latest")
            self._file.attrs.update({**root_attrs, **keep})
            self._create_datasets(old.extra_spec, old.diameter)
            if n_frames:
                self._copy_committed(old)
        self._commit(n_frames)
        self.last_frame = n_frames - 1
        os.replace(self._tmp, self.path)
        self._renamed = True
        log.info("resuming %s after frame %d", self.path, self.last_frame)

    def _copy_committed(self, old: "Trajectory") -> None:
        f, g = self._file, old._file
        last = {name: old._index[name][-1] for name, _ in _FRAME_FIELDS}
        limits = {"cells": last["cell_offset"] + last["n"], "lineage": last["lineage_rows"],
                  "divisions": last["division_rows"], "exits": last["exit_rows"],
                  "state": last["state_offset"] + last["state_size"]}
        groups = {"cells": [n for n, *_ in _CELL_FIELDS], "extra": list(old.extra_spec),
                  **{t: [n for n, _ in cols] for t, cols in _TABLES.items()}, "state": ["json"]}
        for group, names in groups.items():
            stop = int(limits["cells" if group == "extra" else group])
            if stop == 0:  # (a version-1 file has no exits group)
                continue
            for name in names:
                src, dst = g[f"{group}/{name}"], f[f"{group}/{name}"]
                for start in range(0, stop, _COPY_BLOCK):
                    _append(dst, start, src[start:min(stop, start + _COPY_BLOCK)])
        for name, _ in _FRAME_FIELDS:
            _append(f[f"frames/{name}"], 0, old._index[name])
        self._cursor = {k: int(v) for k, v in limits.items()}
        f.flush()

    def _commit(self, n_frames: int) -> None:
        self._file.flush()
        self._file["frames/committed"][0] = n_frames
        self._file.flush()

    # ------------------------------------------------------------------ public API
    def add_lineage(self, id, parent, birth_time) -> None:
        """Queue lineage rows for cells born (seeds included): ids, parent ids (-1 for seeds),
        birth times [sqrt(d/g)]. Written with the next frame."""
        self._queue("lineage", id, parent, birth_time)

    def add_divisions(self, id, division_time) -> None:
        """Queue division rows: ids of cells that divided and the time [sqrt(d/g)] they did."""
        self._queue("divisions", id, division_time)

    def add_exits(self, id, exit_time) -> None:
        """Queue exit rows: ids of cells removed through a channel's open end and the time
        [sqrt(d/g)] they left. Written with the next frame."""
        self._queue("exits", id, exit_time)

    def _queue(self, table: str, *columns) -> None:
        cols = _TABLES[table]
        arrays = [np.atleast_1d(np.asarray(c, dtype=dt)) for c, (_, dt) in zip(columns, cols)]
        if any(a.ndim != 1 or a.shape != arrays[0].shape for a in arrays):
            shapes = ", ".join(f"{n}={a.shape}" for a, (n, _) in zip(arrays, cols))
            raise ValueError(f"{table}: columns must be 1-D of equal length, got {shapes}")
        self._pending[table].append(arrays)

    def append_frame(self, colony: Colony, *, extra: dict[str, np.ndarray] | None = None,
                     state: dict | None = None) -> int:
        """Write pending lineage/division rows and one frame, then commit; returns the frame index.

        ``extra`` holds per-cell arrays with N rows (e.g. ``force`` (N, dim)); ``state`` is a
        JSON-able dict (RNG state, next id, ...) returned unchanged by :meth:`Trajectory.state`.
        """
        if colony.dim != self.dim:
            raise ValueError(f"colony: dim {colony.dim} does not match the trajectory's dim {self.dim}")
        extra = {k: np.asarray(v) for k, v in (extra or {}).items()}
        for name, arr in extra.items():
            if arr.ndim == 0 or arr.shape[0] != colony.n:
                raise ValueError(f"extra[{name!r}]: expected {colony.n} rows, got shape {arr.shape}")
        spec = {k: (v.dtype.str, v.shape[1:]) for k, v in extra.items()}
        if self._extra_spec is None:
            self._create_datasets(spec, colony.diameter)
        elif set(spec) != set(self._extra_spec):
            raise ValueError(f"extra: this file stores {sorted(self._extra_spec)}, got {sorted(spec)} "
                             "(the set of extra arrays is fixed by the first frame)")
        if self._failed or self._full:
            raise OutputError(f"{self.path}: an earlier write failed; no more frames can be added")
        good = self.last_frame + 1
        keeps = f"frames 0..{good - 1}" if good else "no frame"
        try:
            self._reserve(colony.n, extra)
        except OSError as exc:  # nothing of this frame was written: the file is intact
            self._full = True
            raise OutputError(f"{self.path}: no room for frame {good} ({exc.strerror or exc}); "
                              f"the file keeps {keeps}") from None
        try:
            return self._append_frame(colony, extra, state)
        except (OSError, RuntimeError) as exc:  # h5py reports failed writes as either
            self._failed = True
            reason = getattr(exc, "strerror", None) or (str(exc).splitlines() or [type(exc).__name__])[0]
            raise OutputError(f"{self.path}: writing frame {good} failed ({reason}); "
                              f"the file keeps {keeps}") from None

    def _reserve(self, n: int, extra: dict) -> None:
        """Allocate on disk, beyond the file's end, the space the next frame's chunks need
        (plus RESERVE_MARGIN for metadata), so that a full disk or quota stops the run before
        HDF5 writes anything of the frame. Raises OSError (ENOSPC, EDQUOT, EFBIG) if there is no
        room; file systems without allocation support are skipped."""
        if self._fd is None:
            return
        f, cur = self._file, self._cursor
        rows = {"cells": n, **{t: sum(len(r[0]) for r in self._pending[t]) for t in _TABLES}, "state": 1 << 16}
        need = RESERVE_MARGIN
        for group in ("cells", "extra", "frames", *_TABLES, "state"):
            if group not in f:
                continue
            key = "cells" if group == "extra" else group
            for ds in f[group].values():
                if ds.chunks is None:
                    continue
                start = self.last_frame + 1 if group == "frames" else cur[key]
                add = 1 if group == "frames" else rows[key]
                chunk = ds.chunks[0]
                new_chunks = -(-(start + add) // chunk) - (-(-start // chunk))
                need += new_chunks * chunk * ds.dtype.itemsize * int(np.prod(ds.chunks[1:], dtype=np.int64))
        try:
            os.posix_fallocate(self._fd, int(f.id.get_filesize()), int(need))
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
                raise
            log.debug("%s: no space reservation (%s)", self.path, exc)
            self._fd_close()

    def _fd_close(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)

    def _append_frame(self, colony: Colony, extra: dict, state: dict | None) -> int:
        f, cur = self._file, dict(self._cursor)
        for table, cols in _TABLES.items():
            if self._pending[table]:
                start = cur[table]
                for i, (name, _) in enumerate(cols):
                    data = np.concatenate([row[i] for row in self._pending[table]])
                    cur[table] = _append(f[f"{table}/{name}"], start, data)
        state_bytes = np.frombuffer(json.dumps(state or {}, default=_json_default).encode(), dtype=np.uint8)
        state_offset = cur["state"]
        cur["state"] = _append(f["state/json"], state_offset, state_bytes)
        start = cur["cells"]
        for name, _, _ in _CELL_FIELDS:
            _append(f[f"cells/{name}"], start, getattr(colony, name))
        for name, arr in extra.items():
            _append(f[f"extra/{name}"], start, arr.astype(self._extra_spec[name][0], copy=False)
                    .reshape((colony.n, *self._extra_spec[name][1])))
        cur["cells"] = start + colony.n
        k = self.last_frame + 1
        row = {"t": colony.t, "step": colony.step, "cell_offset": start, "n": colony.n,
               "lineage_rows": cur["lineage"], "division_rows": cur["divisions"], "exit_rows": cur["exits"],
               "state_offset": state_offset, "state_size": len(state_bytes)}
        for name, dtype in _FRAME_FIELDS:
            _append(f[f"frames/{name}"], k, np.array([row[name]], dtype=dtype))
        self._commit(k + 1)
        self._cursor = cur
        self._pending = {name: [] for name in _TABLES}
        self.last_frame = k
        if k + 1 >= self._publish_after:
            self._publish()
        return k

    def close(self, failed: bool = False) -> None:
        """Flush, close, publish and release the lock.

        A file with no frame yet is still left as a valid, empty trajectory. With
        ``failed=True`` (the run stopped on an error) a file not yet published replaces
        nothing: if a file already exists at ``path`` it is kept and the new frames are
        dropped; otherwise the frames written so far are published.
        """
        f = self._file
        if f is None or not f.id.valid:
            self._fd_close()
            self._lock.release()
            return
        try:
            if self._failed:  # after an I/O error: close without more writes, keep what is committed
                with contextlib.suppress(Exception):
                    f.close()
                if not self._renamed and not self.path.exists():
                    with contextlib.suppress(OSError):
                        self._publish()
                return
            if failed and not self._renamed and self.path.exists():
                f.close()
                self._tmp.unlink(missing_ok=True)
                log.warning("%s: kept the existing file; the failed run's %d frame(s) were not written over it",
                            self.path, self.last_frame + 1)
                return
            if self._extra_spec is None:
                self._create_datasets({}, 1.0)
            f.close()
            self._publish()
        finally:
            self._fd_close()
            self._lock.release()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(failed=exc_type is not None)


class Trajectory:
    """Read a sessile trajectory (also while a writer is still appending to it).

    ``len(traj)`` is the number of complete frames; partially written data is never returned.
    """

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise InputError(f"{self.path}: file not found")
        if self.path.is_dir() or not h5py.is_hdf5(self.path):
            raise InputError(f"{self.path}: not an HDF5 file")
        # Open normally first: that checks the file against its recorded size, whereas SWMR
        # reading skips the check and retries a truncated file's metadata reads practically
        # forever. Only a file marked as open by a writer (live, or killed) is read in SWMR mode.
        try:
            self._file = h5py.File(self.path, "r")
        except OSError as exc:
            if "already open for" not in str(exc):
                raise self._invalid(f"cannot open the HDF5 file: {exc}") from None
            try:
                self._file = _open_swmr_read(self.path)
            except (OSError, KeyError) as exc2:
                raise self._invalid(f"cannot open the HDF5 file: {exc2}") from None
        try:
            self._load_header()
        except InputError:
            self._file.close()
            raise
        except (KeyError, OSError, ValueError, TypeError, RuntimeError, AttributeError) as exc:
            self._file.close()
            raise InputError(f"{self.path}: not a valid sessile trajectory ({_short(exc)})") from None

    def _invalid(self, what) -> InputError:
        return InputError(f"{self.path}: not a valid sessile trajectory ({_short(what)})")

    def _load_header(self) -> None:
        f = self._file
        self.attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
        if self.attrs.get("format") != FORMAT_NAME:
            raise InputError(f"{self.path}: not a sessile trajectory (no format={FORMAT_NAME!r} attribute)")
        if int(self.attrs.get("format_version", -1)) > FORMAT_VERSION:
            raise InputError(f"{self.path}: format version {self.attrs['format_version']} is newer than "
                             f"this sessile reads ({FORMAT_VERSION}); upgrade sessile")
        self.format_version = int(self.attrs.get("format_version", -1))
        self.dim = int(self.attrs["dim"])
        self.version = str(self.attrs["sessile_version"])
        self.config_json = str(self.attrs["config_json"])
        self.diameter = float(self.attrs.get("diameter", 1.0))
        if "frames" not in f:
            raise self._invalid("no frame datasets; was the writer killed before its first frame?")
        try:
            json.loads(self.config_json)
        except ValueError:
            raise self._invalid("the config_json attribute is not JSON") from None
        old = self.format_version < 2
        self._frame_fields = [(n, t) for n, t in _FRAME_FIELDS if not (old and n in _V2_FRAME_FIELDS)]
        self._tables = {t: cols for t, cols in _TABLES.items() if not (old and t in _V2_TABLES)}
        required = ([f"cells/{n}" for n, *_ in _CELL_FIELDS] + [f"frames/{n}" for n, _ in self._frame_fields]
                    + ["frames/committed", "state/json", "extra"]
                    + [f"{t}/{n}" for t, cols in self._tables.items() for n, _ in cols])
        missing = [name for name in required if name not in f]
        if missing:
            raise self._invalid(f"missing {missing[0]}")
        self._check_objects(required)
        self.refresh()

    def _check_objects(self, names) -> None:
        """Open every object (its header is read and checksummed: flipped bytes there fail now,
        not in the middle of a command) and check the per-cell datasets' shapes."""
        f = self._file
        for name in names:
            try:
                obj = f[name]
                shape = obj.shape if isinstance(obj, h5py.Dataset) else None
            except (KeyError, OSError, RuntimeError, ValueError, TypeError) as exc:
                raise self._invalid(f"{name}: {exc}") from None
            if shape is not None and name.startswith("cells/"):
                field = name.split("/", 1)[1]
                trailing = next(t(self.dim) for n, _, t in _CELL_FIELDS if n == field)
                if shape[1:] != trailing:
                    raise self._invalid(f"{name} has shape {shape}, expected (rows, {', '.join(map(str, trailing))})"
                                        if trailing else f"{name} has shape {shape}, expected (rows,)")
            elif shape is not None and len(shape) != 1:
                raise self._invalid(f"{name} has shape {shape}, expected one dimension")

    def refresh(self) -> None:
        """Re-read the frame index (to see frames committed since opening, while a run goes on)."""
        f = self._file
        if f.swmr_mode:
            for ds in (f["frames/committed"], *(f[f"frames/{n}"] for n, _ in self._frame_fields)):
                ds.refresh()
        n = int(f["frames/committed"][0])
        self._index = {name: f[f"frames/{name}"][:n] for name, _ in self._frame_fields}
        for name, dtype in _FRAME_FIELDS:  # a version-1 file: no rows of the later tables
            if name not in self._index:
                self._index[name] = np.zeros(n, dtype=dtype)
        if any(len(v) != n for v in self._index.values()):
            raise self._invalid(f"corrupt frame index: {n} frames committed, fewer indexed")
        for name in ("n", "cell_offset", "lineage_rows", "division_rows", "exit_rows", "state_offset", "state_size"):
            if n and np.any(self._index[name] < 0):
                k = int(np.flatnonzero(self._index[name] < 0)[0])
                raise self._invalid(f"frame {k} has {name} = {int(self._index[name][k])}")
        self.extra_spec = {k: (ds.dtype.str, ds.shape[1:]) for k, ds in f["extra"].items()}
        if n:
            end = int(self._index["cell_offset"][-1] + self._index["n"][-1])
            if end > f["cells/id"].shape[0]:
                raise self._invalid(f"frame {n - 1} points past the cell data")

    # ------------------------------------------------------------------ frames
    @property
    def n_frames(self) -> int:
        return len(self._index["t"])

    def __len__(self) -> int:
        return self.n_frames

    @property
    def config(self) -> dict:
        """The resolved configuration as a dict (parsed ``config_json``)."""
        try:
            return json.loads(self.config_json)
        except ValueError:
            raise self._invalid("the config_json attribute is not JSON") from None

    @property
    def extra_names(self) -> list[str]:
        return sorted(self.extra_spec)

    def _check_index(self, k: int) -> int:
        n = self.n_frames
        k = int(k)
        if not -n <= k < n:
            have = f"{n} frames: 0..{n - 1}" if n else "no frames"
            raise InputError(f"frame {k} does not exist (file has {have})")
        return k % n

    def _rows(self, k: int) -> slice:
        start = int(self._index["cell_offset"][k])
        return slice(start, start + int(self._index["n"][k]))

    def frame(self, k: int = -1) -> Colony:
        """The colony at frame ``k`` (negative counts from the end), all arrays bit-exact."""
        k = self._check_index(k)
        rows = self._rows(k)
        f = self._file
        try:
            data = {name: f[f"cells/{name}"][rows] for name, _, _ in _CELL_FIELDS}
        except (KeyError, OSError, RuntimeError, ValueError) as exc:
            raise self._invalid(f"frame {k}: {exc}") from None
        try:
            colony = Colony(**data, t=float(self._index["t"][k]), step=int(self._index["step"][k]),
                            diameter=self.diameter)
        except InputError as exc:
            raise InputError(f"{self.path}: frame {k}: {exc}") from None
        check_magnitudes(colony.x, colony.length, f"{self.path}: frame {k}")
        return colony

    def __getitem__(self, key):
        """``traj[k]``: the Colony at frame k (negative counts from the end); ``traj[a:b:s]``:
        a list of the Colonies of those frames (Python slice rules)."""
        if isinstance(key, slice):
            return [self.frame(k) for k in range(*key.indices(self.n_frames))]
        if isinstance(key, (bool, np.bool_)) or not isinstance(key, (int, np.integer)):
            raise InputError(f"frame: expected an integer or a slice, got {type(key).__name__}")
        return self.frame(int(key))

    def __iter__(self):
        """The Colony of every complete frame, in order (one frame read at a time)."""
        for k in range(self.n_frames):
            yield self.frame(k)

    def frames_info(self) -> list[dict]:
        """One ``{index, step, t, n}`` dict per complete frame."""
        idx = self._index
        return [{"index": k, "step": int(idx["step"][k]), "t": float(idx["t"][k]), "n": int(idx["n"][k])}
                for k in range(self.n_frames)]

    def extra(self, k: int, name: str) -> np.ndarray:
        """Per-cell extra array ``name`` (e.g. ``force`` (N, dim)) of frame ``k``."""
        k = self._check_index(k)
        if name not in self.extra_spec:
            raise InputError(f"extra array {name!r} not in {self.path} (has: {', '.join(self.extra_names) or 'none'})")
        try:
            return self._file[f"extra/{name}"][self._rows(k)]
        except (KeyError, OSError, RuntimeError, ValueError) as exc:
            raise self._invalid(f"extra/{name} of frame {k}: {exc}") from None

    def state(self, k: int = -1) -> dict:
        """The ``state`` dict stored with frame ``k`` ({} if none was given)."""
        k = self._check_index(k)
        start, size = int(self._index["state_offset"][k]), int(self._index["state_size"][k])
        try:
            raw = self._file["state/json"][start:start + size]
            return json.loads(raw.tobytes().decode()) if size else {}
        except (UnicodeDecodeError, ValueError) as exc:
            raise self._invalid(f"the state of frame {k} is not UTF-8 JSON ({type(exc).__name__})") from None
        except (KeyError, OSError, RuntimeError) as exc:
            raise self._invalid(f"state of frame {k}: {exc}") from None

    def lineage(self):
        """pandas DataFrame of all cells born up to the last frame: id, parent, birth_time,
        division_time (NaN for cells that have not divided) and exit_time (the time a cell
        left a channel through an open end; NaN while it is present, and for every cell of a
        version-1 file, which records no exits)."""
        import pandas as pd

        try:
            return self._lineage(pd)
        except (KeyError, OSError, RuntimeError, ValueError) as exc:
            raise self._invalid(f"lineage: {exc}") from None

    def _lineage(self, pd):
        f = self._file
        n_lin = int(self._index["lineage_rows"][-1]) if self.n_frames else 0
        n_div = int(self._index["division_rows"][-1]) if self.n_frames else 0
        table = pd.DataFrame({name: f[f"lineage/{name}"][:n_lin] for name, _ in _TABLES["lineage"]})
        div = pd.Series(f["divisions/division_time"][:n_div], index=f["divisions/id"][:n_div])
        div = div[~div.index.duplicated(keep="last")]
        table["division_time"] = table["id"].map(div).astype(np.float64)
        n_exit = int(self._index["exit_rows"][-1]) if self.n_frames else 0
        if n_exit:
            ex = pd.Series(f["exits/exit_time"][:n_exit], index=f["exits/id"][:n_exit])
            table["exit_time"] = table["id"].map(ex[~ex.index.duplicated(keep="last")]).astype(np.float64)
        else:
            table["exit_time"] = np.nan
        return table

    def close(self) -> None:
        if self._file.id.valid:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _short(exc, limit: int = 200) -> str:
    """One line of at most ``limit`` characters of an error message."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def write_colony(path, colony: Colony, *, config_json: str | None = None, source: str | None = None,
                 overwrite: bool = True) -> None:
    """Write one colony as a one-frame trajectory (used by importers); lineage from id/parent.
    An existing file is replaced (atomically, once the new one is complete) only if ``overwrite``."""
    attrs = {"source": source} if source is not None else None
    with TrajectoryWriter(path, config_json=config_json or "{}", dim=colony.dim, attrs=attrs,
                          overwrite=overwrite, publish_after=2) as writer:
        writer.add_lineage(colony.id, colony.parent, colony.birth_time)
        writer.append_frame(colony)


def read_colony(path, frame: int = -1) -> Colony:
    """The colony at ``frame`` of a sessile trajectory file."""
    with Trajectory(path) as traj:
        return traj.frame(frame)
