"""Where a study's (or a calibration's) tasks run: one small interface over a local
process pool and a ``dask.distributed`` cluster.

Both are :class:`concurrent.futures.Executor` objects, so the code that submits tasks
is the same everywhere: ``executor.submit(fn, *args)`` with a top-level (picklable)
function, and :func:`concurrent.futures.as_completed` over the futures.

- **Local** (:func:`local_executor`): a :class:`~concurrent.futures.ProcessPoolExecutor`
  with ``workers`` processes (default: one per core), started with ``spawn`` so that no
  numba thread pool is forked, each worker limited to one numba thread.
- **Dask** (:func:`dask_executor`): ``distributed.Client(address).get_executor()``;
  ``address = "local"`` starts a :class:`distributed.LocalCluster` of ``workers``
  single-threaded worker processes. Dask does the scheduling, retries and transport;
  nothing of that is written here. Task results are written by the workers into the
  study folder, which must therefore be on a file system that every worker sees (on a
  cluster: a shared home or scratch directory).

Use :func:`open_executor`, a context manager that picks one of the two from the
command-line options and shuts it down on exit.

**Ctrl-C.** The terminal sends SIGINT to the whole process group. The workers never see it:
each is started with SIGINT blocked (:func:`sessile.interrupts.sigint_blocked`; the local
pool's processes through :class:`_QuietSpawnContext`, a LocalCluster's through the threads
that dask starts them from) and keeps it blocked and ignored. The driver alone gets the
KeyboardInterrupt; :func:`open_executor` then stops the workers at once (the running tasks
are lost, as a killed task is; results are written atomically) instead of waiting for them.
"""
from __future__ import annotations

import contextlib
import logging
import multiprocessing.context
import os
import re
from concurrent.futures import Executor, ProcessPoolExecutor

from ..config import clip_value
from ..errors import InputError
from ..interrupts import exit_with_parent, ignore_sigint, sigint_blocked

__all__ = ["default_workers", "local_executor", "dask_executor", "open_executor", "worker_init",
           "check_scheduler", "probe_scheduler"]

log = logging.getLogger(__name__)


def default_workers() -> int:
    """One worker per core available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def worker_init(watch_parent: bool = False, leave_ctrl_c: bool = True) -> None:
    """Limit a worker to one numba thread (the workers already use every core), and leave
    Ctrl-C to the driver (SIGINT ignored and blocked; the module docstring says why).

    ``watch_parent``: exit when the parent process dies, so that a driver killed with
    SIGKILL leaves no orphan workers (a task being written then is lost, as a killed
    task should be; results are written atomically, so nothing half-written remains).
    ``leave_ctrl_c``: False for the workers of a remote dask cluster, which are not in our
    process group and keep their own SIGINT handling.
    """
    import threading

    if leave_ctrl_c:
        ignore_sigint()  # the driver handles Ctrl-C and stops the workers (module docstring)
    try:
        from tqdm import tqdm

        # every tqdm bar, a disabled one too, takes a lock that tqdm makes a multiprocessing
        # RLock (a named semaphore) on first use; a worker stopped by the driver cannot free
        # it, and the resource tracker then warns of "leaked semaphore objects". A worker
        # draws no bars for other processes, so a thread lock is enough.
        tqdm.set_lock(threading.RLock())
    except ImportError:  # pragma: no cover - tqdm is a dependency
        pass
    os.environ["NUMBA_NUM_THREADS"] = "1"
    if watch_parent:
        exit_with_parent()  # the driver was killed (kill -9): do not run on as an orphan
    try:
        import numba
        from numba.core import config as numba_config

        # numba may be imported already: a spawned worker first re-imports the parent's main
        # module, and the `sessile` console script imports sessile.cli (hence numba) at its top.
        # Its config then holds the machine's thread count while the variable says 1, and the
        # first compilation after the threads launch (a cold cache) failed with "Cannot set
        # NUMBA_NUM_THREADS to a different value once the threads have been launched". Reload
        # it before set_num_threads launches the threads, so that both say 1.
        numba_config.reload_config()
        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - numba's threading layer refused; not fatal
        log.debug("could not limit numba threads in a worker", exc_info=True)


def _check_workers(workers) -> int:
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"--workers: expected a positive number of worker processes, got {workers!r}")
    if workers > 4096:
        raise InputError(f"--workers: {workers} worker processes is beyond any machine; give at most 4096")
    return workers


class _QuietSpawnProcess(multiprocessing.context.SpawnProcess):
    """A spawned process started with SIGINT blocked: a Ctrl-C sent to the process group
    while its interpreter starts (before any initializer runs) cannot interrupt it."""

    def start(self):
        with sigint_blocked(spawn=True):
            super().start()


class _QuietSpawnContext(multiprocessing.context.SpawnContext):
    """The ``spawn`` start method, with processes started by :class:`_QuietSpawnProcess`."""

    Process = _QuietSpawnProcess


def local_executor(workers: int | None = None) -> Executor:
    """A process pool of ``workers`` processes (default one per core), one numba thread each,
    that leave Ctrl-C to this process (the module docstring)."""
    n = _check_workers(workers)
    return ProcessPoolExecutor(max_workers=n, mp_context=_QuietSpawnContext(),
                               initializer=worker_init, initargs=(True,))


def _stop_local(ex: ProcessPoolExecutor) -> None:
    """Stop a process pool now: cancel the queued tasks and terminate the running workers
    (``ProcessPoolExecutor`` has no public way to do so before Python 3.14)."""
    import multiprocessing

    processes = list((getattr(ex, "_processes", None) or {}).values())
    # a worker whose start a Ctrl-C ended (raised as the start's SIGINT block ends) is running
    # but not yet listed by the pool
    processes += [p for p in multiprocessing.active_children()
                  if isinstance(p, _QuietSpawnProcess) and p not in processes]
    ex.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in processes:
        with contextlib.suppress(Exception):
            p.join(5)
    ex.shutdown(wait=True)


class _DaskExecutor:
    """A dask ``ClientExecutor`` with the client (and a LocalCluster we started) that must
    be closed with it."""

    def __init__(self, client, cluster=None):
        self.client = client
        self.cluster = cluster
        self._executor = client.get_executor()

    def submit(self, fn, /, *args, **kwargs):
        return self._executor.submit(fn, *args, **kwargs)

    def map(self, fn, *iterables, **kwargs):
        return self._executor.map(fn, *iterables, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        try:
            if cancel_futures:  # the tasks still queued or running are dropped, not waited for
                self.client.cancel(list(getattr(self._executor, "_futures", ())), force=True)
            self._executor.shutdown(wait=wait and not cancel_futures)
        finally:
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()

    def abort(self) -> None:
        """Stop now (Ctrl-C): drop the queued and running tasks and close the cluster. The
        shutdown chatter of a LocalCluster we started (tasks cancelled, the scheduler gone)
        is not shown; a remote cluster's workers, which outlive us, keep their logging."""
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.client.run(_quiet_dask_logs)
            _quiet_dask_logs()
        self.shutdown(wait=False, cancel_futures=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()
        return False


def _quiet_dask_logs() -> None:
    """Show no more of dask's (and its tornado loop's) log records in this process: a
    LocalCluster worker that is about to be closed, or the driver that closes it. dask's
    logging config gives some of its loggers their own level, so each is set."""
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] in ("distributed", "tornado")]
    for name in ("distributed", "tornado", *names):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


#: One DNS label of a host name (RFC 1123): letters, digits and inner hyphens, 1-63 characters.
_HOST_LABEL = re.compile(r"^(?!-)[A-Za-z0-9-]{1,63}(?<!-)$")


def check_scheduler(address) -> tuple[str, int] | None:
    """The (host, port) of a ``--scheduler`` address ``tcp://host:port``, or None for ``"local"``;
    anything else raises :class:`InputError` in one line naming the address: another scheme,
    no host or port, a port outside 1-65535, a path or user part, a host that is neither an
    IPv4 address, a bracketed IPv6 address (``tcp://[::1]:8786``) nor a host name. Nothing is
    contacted (:func:`dask_executor` probes the address)."""
    import ipaddress
    from urllib.parse import urlsplit

    text = str(address).strip()
    if not text:
        raise InputError("--scheduler: empty address; give tcp://host:port or 'local'")
    if text == "local":
        return None
    shown = repr(clip_value(text))
    if "://" not in text:
        raise InputError(f"--scheduler: {shown} is not an address; give tcp://host:port or 'local'")
    try:
        parts = urlsplit(text)
        port = parts.port
    except ValueError as exc:  # a bad IPv6 bracket or a port beyond 65535
        raise InputError(f"--scheduler: {shown} is not a valid tcp://host:port address ({exc})") from None
    if parts.scheme != "tcp":
        raise InputError(f"--scheduler: {shown} has the scheme {parts.scheme!r}; give tcp://host:port or 'local'")
    if parts.username is not None or parts.path not in ("", "/") or parts.query or parts.fragment:
        raise InputError(f"--scheduler: {shown} has more than a host and a port; give tcp://host:port")
    host = parts.hostname
    if not host or port is None:
        raise InputError(f"--scheduler: {shown} needs a host and a port, e.g. tcp://host:8786")
    if not 1 <= port <= 65535:
        raise InputError(f"--scheduler: {shown} has port {port}; give a port from 1 to 65535")
    bracketed = parts.netloc.rsplit(":", 1)[0].startswith("[")
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        ip = None
    if bracketed and (ip is None or ip.version != 6):
        raise InputError(f"--scheduler: {shown}: {host!r} in brackets is not an IPv6 address")
    if ip is None and (len(host) > 253 or host.replace(".", "").isdigit()
                       or not all(_HOST_LABEL.match(label) for label in host.rstrip(".").split("."))):
        raise InputError(f"--scheduler: {shown}: {host!r} is neither an IP address nor a host name")
    return host, port


def probe_scheduler(address: str, timeout: float = 10.0) -> None:
    """Fail fast, in one line, when nothing listens at a tcp:// address (dask's own client
    would retry until its timeout)."""
    import socket

    where = check_scheduler(address)
    if where is None:
        return
    try:
        socket.create_connection(where, timeout=timeout).close()
    except OSError as exc:
        raise InputError(f"--scheduler: no dask scheduler answers at {address} "
                         f"({exc.strerror or type(exc).__name__})") from None


def dask_executor(address: str, workers: int | None = None, *, timeout: float = 10.0) -> _DaskExecutor:
    """An executor on the dask cluster at ``address`` (``tcp://host:8786``), or on a new
    :class:`distributed.LocalCluster` of ``workers`` single-threaded processes when
    ``address == "local"``.

    An address that does not answer within ``timeout`` seconds raises
    :class:`~sessile.errors.InputError` naming it.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - distributed is a dependency
        raise InputError("--scheduler: dask.distributed is not installed (pip install 'dask[distributed]')") from None
    address = str(address).strip()
    check_scheduler(address)
    if address == "local":
        n = _check_workers(workers)
        # dask starts the worker processes from its event-loop thread, which LocalCluster
        # starts here: with SIGINT blocked, that thread and every process it starts inherit
        # the block, so a Ctrl-C reaches this process alone. One arriving meanwhile is
        # raised once the cluster is up, and the cluster is then closed cleanly.
        cluster = client = None
        try:
            with sigint_blocked(spawn=True):
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
                client = Client(cluster)
                client.run(worker_init)
        except BaseException:  # a Ctrl-C held back by the block is raised as it ends
            if client is not None:
                client.close()
            if cluster is not None:
                cluster.close()
            raise
        return _DaskExecutor(client, cluster)
    probe_scheduler(address, timeout)
    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler: no dask scheduler answers at {address} ({type(exc).__name__})") from None
    client.run(worker_init, leave_ctrl_c=False)
    return _DaskExecutor(client)


@contextlib.contextmanager
def open_executor(workers: int | None = None, scheduler: str | None = None):
    """The executor chosen by ``--workers`` / ``--scheduler``, shut down on exit.

    ``scheduler`` None: a local process pool of ``workers``; otherwise a dask cluster
    (:func:`dask_executor`).
    """
    ex = local_executor(workers) if scheduler is None else dask_executor(scheduler, workers)
    try:
        yield ex
    except KeyboardInterrupt:  # Ctrl-C: stop the workers now rather than wait for their tasks
        _stop_local(ex) if scheduler is None else ex.abort()
        raise
    except BaseException:
        ex.shutdown(wait=True, cancel_futures=True) if scheduler is None else ex.shutdown()
        raise
    else:
        ex.shutdown(wait=True, cancel_futures=True) if scheduler is None else ex.shutdown()
