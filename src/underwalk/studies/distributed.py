"""Running a study's chunks on a Dask cluster (dask.distributed), the results gathered by one writer.

The study engine cuts a sweep into chunks (a scenario's values and a list of
points each) and hands them to :func:`run_chunks`, which sends them to a Dask
cluster and hands each result back, in the caller's process, as it completes:

* ``scheduler="tcp://HOST:PORT"`` (``--scheduler``) connects to a running
  ``dask scheduler`` (started by hand, by dask-jobqueue on SLURM/PBS, ...);
* ``workers=N`` (``--workers``) starts a ``LocalCluster`` of N worker
  processes on this machine, one thread each, and closes it afterwards.

Only the chunk function's *name* and its arguments travel: ``fn`` must be a
top-level function of an importable module, pickled by reference, so every
worker runs the code of its own installed underwalk and compiles the simulator
from its own code cache (``$UNDERWALK_CACHE_DIR`` on the worker; numba's disk
cache makes that once per cache directory, not once per chunk or per worker
when the cache is warm). Compiled code never moves over the network. Since
the caller computes the study's content keys from its own source, each chunk
first checks that its worker runs the same underwalk source
(:func:`run_checked`): a worker with another version fails instead of storing
its numbers under the caller's keys.

Why processes, one thread each: the simulator's single-run functions are numba
``njit`` without ``nogil`` (only the batch's releases the GIL), and the Python
around them (building the scenario, the summary) holds the GIL too, so two
threads of one worker would take turns on one core. A worker process per core runs them side by side. Where a chunk
itself uses threads (the batch's, one per numba thread), a local worker gets
``NUMBA_NUM_THREADS`` = cores / workers so that the processes do not
oversubscribe the cores.

One writer: results come back to the caller, which alone writes the study's
database (``on_result(index, result)``); workers never open it, so a study
file on a laptop works with workers on a cluster's nodes, and SQLite sees one
writer.

Failures
--------
* A chunk that raises on a worker (after ``retries`` re-runs) ends the run
  with one :class:`ChunkError` naming the chunk and the worker's exception;
  the chunks that had finished before are handed over first (nothing lost)
  and the others are cancelled.
* A worker that dies (killed, out of memory, a crash in compiled code): the
  scheduler reruns its chunks on the other workers; a chunk whose workers die
  more than ``distributed.scheduler.allowed-failures`` times (default 3) is
  reported as a :class:`ChunkError`. ``retries`` is for chunks that *raise*
  (Dask keeps the two apart).
* A scheduler that does not answer within ``connect_timeout``, or no chunk
  finishing within ``wait_timeout`` (no workers, all of them stuck): one
  :class:`ClusterError`.

Every wait is bounded (connect, each wait for the next chunk, each result
fetch, closing), and the client and the local cluster are always closed.

dask is an optional extra (``pip install 'underwalk[cluster]'``): this module
imports without it, and :func:`run_chunks` says how to install it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import queue
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any
from urllib.parse import urlsplit

from ..errors import ConfigError, UnderwalkError

__all__ = ["run_chunks", "iter_chunks", "run_checked", "simulate_points", "check_scheduler", "check_workers",
           "ClusterError", "ChunkError", "SCHEMES", "INSTALL_HINT"]

#: protocols of a dask.distributed scheduler address reachable from another process
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
#: what to install when dask is missing
INSTALL_HINT = "pip install 'underwalk[cluster]'"
#: seconds to wait for a scheduler to answer (a running scheduler answers in milliseconds; a batch
#: system's scheduler on another node in well under a second)
CONNECT_TIMEOUT = 10.0
#: seconds to wait for the next chunk to finish: longer than one chunk's work plus the time a batch
#: queue may take to start the first workers
WAIT_TIMEOUT = 3600.0
#: seconds to fetch one finished chunk's result (small: a chunk's metrics) and to close the client/cluster
FETCH_TIMEOUT = 120.0
CLOSE_TIMEOUT = 30.0
#: local workers per core at most: each worker is a process running one chunk at a time, so more
#: processes than cores only share them (and each holds its own copy of the compiled code)
WORKERS_PER_CORE = 4


class ClusterError(UnderwalkError, RuntimeError):
    """The cluster could not be reached or stopped making progress."""


class ChunkError(ClusterError):
    """A chunk failed on a worker.

    Attributes
    ----------
    index : int
        The chunk's position in ``chunks``.
    handed : int
        Chunks whose results were handed over before this error was raised.
    """

    def __init__(self, message: str, index: int, handed: int):
        super().__init__(message)
        self.index = index
        self.handed = handed


def check_workers(workers: object) -> int:
    """``workers`` as a positive int within :data:`WORKERS_PER_CORE` x the cores of this machine.

    Raises
    ------
    ConfigError
        Not an int (a bool, a float, text), below 1 or above the bound; the message names ``--workers``.
    """
    if isinstance(workers, bool) or not isinstance(workers, int):
        raise ConfigError(f"--workers {workers!r}: must be a whole number of worker processes (1, 2, ...)")
    if workers < 1:
        raise ConfigError(f"--workers {workers}: must be at least 1 (the number of local worker processes)")
    cores = os.cpu_count() or 1
    bound = WORKERS_PER_CORE * cores
    if workers > bound:
        raise ConfigError(f"--workers {workers}: above {bound} ({WORKERS_PER_CORE} x the {cores} cores of this machine);"
                          " each worker is a process running one chunk at a time, so more only share the cores")
    return workers


def check_scheduler(address: object) -> str:
    """A scheduler address ``PROTOCOL://HOST:PORT`` (``HOST:PORT`` means tcp), checked and returned.

    Raises
    ------
    ConfigError
        Not text, an unknown protocol, no host, a port that is not 1..65535, a path or a query;
        the message names ``--scheduler``.
    """
    usage = "give PROTOCOL://HOST:PORT as `dask scheduler` prints it, e.g. tcp://10.0.0.5:8786"
    if not isinstance(address, str) or not address.strip():
        raise ConfigError(f"--scheduler {address!r}: not a scheduler address; {usage}")
    text = address.strip()
    full = text if "://" in text else f"tcp://{text}"
    try:
        parts = urlsplit(full)
        port = parts.port
    except ValueError as exc:        # a port that is not a number or out of range, a bad IPv6 bracket
        raise ConfigError(f"--scheduler {address!r}: not a scheduler address ({exc}); {usage}") from None
    if parts.scheme not in SCHEMES:
        raise ConfigError(f"--scheduler {address!r}: unknown protocol {parts.scheme!r} (one of {', '.join(SCHEMES)});"
                          f" {usage}")
    if not parts.hostname:
        raise ConfigError(f"--scheduler {address!r}: no host; {usage}")
    if port is None or port == 0:
        raise ConfigError(f"--scheduler {address!r}: no port (the scheduler listens on 8786 unless told otherwise);"
                          f" {usage}")
    if parts.path not in ("", "/") or parts.query or parts.fragment or parts.username or parts.password:
        raise ConfigError(f"--scheduler {address!r}: a scheduler address has no path, query or user; {usage}")
    return full.rstrip("/")


def _check_fn(fn: object) -> Callable:
    """``fn`` must travel by name: a top-level function of an importable module (pickled by reference)."""
    name = getattr(fn, "__qualname__", None)
    module = getattr(fn, "__module__", None)
    if not callable(fn) or name is None or module is None:
        raise TypeError(f"fn = {fn!r}: must be a top-level function of an importable module")
    if "<" in name or module == "__main__":
        raise TypeError(f"fn = {module}.{name}: must be a top-level function of an importable module (not a lambda,"
                        " a nested function or one defined in __main__): workers import it from their own installation"
                        " instead of receiving code")
    try:
        pickle.dumps(fn)
    except Exception as exc:  # noqa: BLE001 - any pickling failure means the same thing here
        raise TypeError(f"fn = {module}.{name}: cannot be pickled by reference ({exc})") from None
    return fn


def _check_chunks(chunks: object) -> list[tuple]:
    if isinstance(chunks, (str, bytes)) or not isinstance(chunks, Sequence):
        raise TypeError(f"chunks must be a list of argument tuples, got {type(chunks).__name__}")
    out = list(chunks)
    for i, args in enumerate(out):
        if not isinstance(args, tuple):
            raise TypeError(f"chunks[{i}] is a {type(args).__name__}: each chunk is a tuple of fn's positional"
                            " arguments, e.g. (scenario, points)")
    return out


def _target(scheduler: object, workers: object) -> tuple[str | None, int | None]:
    if scheduler is not None and workers is not None:
        raise ConfigError(f"--scheduler {scheduler} and --workers {workers}: give one (--scheduler connects to a"
                          " running cluster, --workers starts a local one)")
    if scheduler is None and workers is None:
        raise ConfigError("run_chunks needs --scheduler ADDRESS (a running Dask cluster) or --workers N (a local"
                          " cluster); a study without either runs in this process, not through here")
    if scheduler is not None:
        return check_scheduler(scheduler), None
    return None, check_workers(workers)


def _require_dask():
    try:
        import distributed
    except ImportError as exc:
        raise UnderwalkError(f"--scheduler / --workers need dask.distributed, which is not installed ({exc}):"
                             f" {INSTALL_HINT}") from None
    return distributed


def _worker_env(workers: int) -> dict[str, str]:
    """Environment of local workers: numba's threads shared out so the processes do not oversubscribe the cores."""
    env = {}
    if "NUMBA_NUM_THREADS" not in os.environ:
        env["NUMBA_NUM_THREADS"] = str(max(1, (os.cpu_count() or 1) // workers))
    return env


@contextlib.contextmanager
def _client(distributed, scheduler: str | None, workers: int | None, connect_timeout: float) -> Iterator[Any]:
    """A connected Client (and the LocalCluster behind it for ``workers``); both closed on the way out."""
    with contextlib.ExitStack() as stack:
        if workers is not None:
            try:
                # no dashboard; the scheduler's HTTP server (health, metrics) on a free port, not 8787, which
                # another cluster may hold
                cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                   host="127.0.0.1", dashboard_address=None,
                                                   scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                                   silence_logs=logging.ERROR, env=_worker_env(workers))
            except (OSError, RuntimeError, TimeoutError) as exc:
                raise ClusterError(f"--workers {workers}: the local Dask cluster did not start: {exc} (a script that"
                                   " starts workers needs its main code under `if __name__ == '__main__':`, since"
                                   " each worker process imports the main module again)") from None
            stack.callback(cluster.close, timeout=CLOSE_TIMEOUT)
            address, flag = cluster.scheduler_address, f"--workers {workers}"
        else:
            address, flag = scheduler, f"--scheduler {scheduler}"
        try:
            client = distributed.Client(address, timeout=connect_timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"{flag}: no Dask scheduler answered there within {connect_timeout:g} s ({exc});"
                               " is `dask scheduler` running at that address, and is its port open from here?") from None
        stack.callback(client.close, timeout=CLOSE_TIMEOUT)
        yield client


def _where(tb) -> str:
    """`` (at file:line in function)`` of the innermost frame of a worker's traceback, or nothing."""
    try:
        frames = traceback.extract_tb(tb) if tb is not None else []
    except Exception:  # noqa: BLE001 - a traceback that cannot be read only loses the location
        frames = []
    if not frames:
        return ""
    f = frames[-1]
    return f" (at {os.path.basename(f.filename)}:{f.lineno} in {f.name})"


def _failure(distributed, future, index: int, n: int, retries: int) -> str:
    """What went wrong with a chunk that did not finish, in one sentence."""
    if future.status == "cancelled":
        return f"chunk {index} of {n} was cancelled on the scheduler (another client, or the scheduler restarted)"
    try:
        exc = future.exception(timeout=FETCH_TIMEOUT)
        tb = future.traceback(timeout=FETCH_TIMEOUT)
    except Exception as fetch:  # noqa: BLE001 - the failure itself could not be fetched: say that
        return f"chunk {index} of {n} failed on a worker; its error could not be fetched: {fetch}"
    if isinstance(exc, distributed.KilledWorker):
        deaths = exc.allowed_failures + 1
        return (f"chunk {index} of {n}: the worker running it died {deaths} time{'s' if deaths != 1 else ''} (the"
                " scheduler's distributed.scheduler.allowed-failures + 1): a crash in compiled code, or out of memory?"
                f" See the worker logs (last worker: {getattr(exc.last_worker, 'address', exc.last_worker)})")
    again = f" (after {retries} {'retry' if retries == 1 else 'retries'})" if retries else ""
    return f"chunk {index} of {n} failed on a worker{again}: {type(exc).__name__}: {exc}{_where(tb)}"


def _code_hash() -> str:
    """The source hash of this process's underwalk (:func:`underwalk.studies.keys.source_hash`)."""
    from .keys import source_hash

    return source_hash()


def run_checked(expected: str, fn: Callable, *args: Any) -> Any:
    """``fn(*args)`` on a worker, after checking that the worker runs the caller's underwalk code.

    The caller computes the study's content keys from its own source; a worker
    with other code would compute other numbers stored under those keys.

    Raises
    ------
    UnderwalkError
        The worker's :func:`~underwalk.studies.keys.source_hash` differs from ``expected``.
    """
    mine = _code_hash()
    if mine != expected:
        raise UnderwalkError(f"this worker runs other underwalk code than the caller (source hash {mine} here,"
                             f" {expected} in the caller): install the same underwalk on every worker; its results"
                             " would be stored under keys of the caller's code")
    return fn(*args)


def iter_chunks(fn: Callable, chunks: Sequence[tuple], *, scheduler: str | None = None, workers: int | None = None,
                retries: int = 1, connect_timeout: float = CONNECT_TIMEOUT, wait_timeout: float = WAIT_TIMEOUT,
                warm_first: bool = True, same_code: bool = True) -> Iterator[tuple[int, Any]]:
    """Run ``fn(*chunk)`` for every chunk on a Dask cluster; an iterator of ``(index, result)`` as each completes.

    The arguments are checked at the call; the cluster is reached at the first
    ``next``. The iterator owns the connection: it closes the client (and the
    local cluster) when it ends, raises or is closed early (``break``).

    Parameters
    ----------
    fn : callable
        A top-level function of an importable module (sent by name; see the module docstring).
    chunks : sequence of tuple
        ``fn``'s positional arguments, one tuple per chunk, picklable (scenario values and points,
        never compiled code).
    scheduler : str, optional
        ``PROTOCOL://HOST:PORT`` of a running scheduler (``--scheduler``).
    workers : int, optional
        Start a LocalCluster of this many worker processes, one thread each (``--workers``).
        Exactly one of ``scheduler`` and ``workers``.
    retries : int
        Re-runs of a chunk that raises (for transient failures: a file system, memory); a worker that
        dies is handled by the scheduler (``distributed.scheduler.allowed-failures``).
    connect_timeout : float
        Seconds to wait for the scheduler to answer [s].
    wait_timeout : float
        Seconds to wait for the next chunk to finish [s]: longer than one chunk takes (the first one
        includes compiling the simulator when the cache is cold, 20-60 s).
    warm_first : bool
        Send the first chunk alone and the others when it has finished: the worker that runs it
        compiles the simulator into the code cache and the others load it from there (when they share
        the cache directory: one machine, or a shared file system), instead of every worker compiling
        the same code at once. It costs the other workers one chunk's wait at the start, and a broken
        study fails on one chunk instead of on all.
    same_code : bool
        Run each chunk through :func:`run_checked`: a worker whose underwalk source differs from this
        process's (another version, an edited checkout) fails its chunks instead of computing numbers
        under this process's content keys.

    Yields
    ------
    (int, object)
        The chunk's index in ``chunks`` and ``fn``'s result, in completion order, each index once.

    Raises
    ------
    ConfigError
        Both or neither of ``scheduler`` and ``workers``; a malformed address; a bad ``workers``.
    TypeError
        ``fn`` not a top-level importable function, a chunk not a tuple.
    ChunkError
        A chunk raised on a worker (or killed its workers); raised after the chunks finished
        before it were yielded.
    ClusterError
        The scheduler did not answer within ``connect_timeout``; no chunk finished within
        ``wait_timeout``; dask is not installed (an UnderwalkError naming ``underwalk[cluster]``).
    """
    fn = _check_fn(fn)
    chunks = _check_chunks(chunks)
    address, workers = _target(scheduler, workers)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ConfigError(f"retries = {retries!r}: must be a whole number >= 0")
    for name, value in (("connect_timeout", connect_timeout), ("wait_timeout", wait_timeout)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or value == float("inf"):
            raise ConfigError(f"{name} = {value!r}: must be a positive number of seconds")
    distributed = _require_dask()
    code = _code_hash() if same_code else None
    return _iterate(distributed, fn, chunks, address, workers, retries, float(connect_timeout), float(wait_timeout),
                    bool(warm_first), code)


def _iterate(distributed, fn, chunks, address, workers, retries, connect_timeout, wait_timeout, warm_first, code):
    """The generator behind :func:`iter_chunks` (the arguments checked before the first ``next``)."""
    if not chunks:
        return
    with _client(distributed, address, workers, connect_timeout) as client:
        yield from _gather(distributed, client, fn, chunks, retries, wait_timeout, warm_first, code)


def _gather(distributed, client, fn: Callable, chunks: list[tuple], retries: int, wait_timeout: float,
            warm_first: bool, code: str | None) -> Iterator[tuple[int, Any]]:
    n = len(chunks)
    # done-callbacks into a queue rather than distributed.as_completed: its timeout is a deadline for the
    # whole iteration, and the bound wanted here is on the wait for the *next* chunk (a study may run for hours)
    finished: queue.Queue[int] = queue.Queue()
    token = uuid.uuid4().hex[:12]   # keys unique per call: two studies on one scheduler never share a task
    futures: list = [None] * n

    def submit(i: int) -> None:
        key = f"underwalk-chunk-{token}-{i}"
        if code is None:
            fut = client.submit(fn, *chunks[i], key=key, pure=False, retries=retries)
        else:
            fut = client.submit(run_checked, code, fn, *chunks[i], key=key, pure=False, retries=retries)
        fut.add_done_callback(lambda _f: finished.put(i))
        futures[i] = fut

    def unfinished() -> list:
        return [f for j, f in enumerate(futures) if f is not None and not handed[j] and f.status != "finished"]

    handed = [False] * n
    try:
        sent = 1 if warm_first else n
        for i in range(sent):
            submit(i)
        count = 0
        failed = None
        for _ in range(n):
            try:
                i = finished.get(timeout=wait_timeout)
            except queue.Empty:
                raise ClusterError(f"no chunk finished within {wait_timeout:g} s ({count} of {n} done): does the cluster"
                                   " have workers, and can they import underwalk? (the scheduler's dashboard or logs"
                                   " say)") from None
            fut = futures[i]
            if fut.status != "finished":
                failed = i
                break
            if sent < n:            # the first chunk compiled into the cache: the others load from it
                for j in range(sent, n):
                    submit(j)
                sent = n
            result = fut.result(timeout=FETCH_TIMEOUT)
            fut.release()           # the worker can forget it: the caller has it now
            handed[i] = True
            count += 1
            yield i, result
        if failed is None:
            return
        message = _failure(distributed, futures[failed], failed, n, retries)
        client.cancel(unfinished())
        for j, fut in enumerate(futures):       # what finished before the failure is handed over: nothing lost
            if fut is not None and not handed[j] and fut.status == "finished":
                result = fut.result(timeout=FETCH_TIMEOUT)
                handed[j] = True
                count += 1
                yield j, result
        rest = n - count - 1
        before = (f"the {count} chunk{'s' if count != 1 else ''} finished before it were handed over" if count
                  else "no chunk had finished before it")
        after = f", the other {rest} cancelled or never sent" if rest else ""
        raise ChunkError(f"{message}; {before}{after}", failed, count)
    finally:
        with contextlib.suppress(Exception):   # an early close or an error: nothing left running for us
            client.cancel(unfinished())


def run_chunks(fn: Callable, chunks: Sequence[tuple], *, scheduler: str | None = None, workers: int | None = None,
               on_result: Callable[[int, Any], None] | None = None, progress: Any = None, retries: int = 1,
               connect_timeout: float = CONNECT_TIMEOUT, wait_timeout: float = WAIT_TIMEOUT,
               warm_first: bool = True, same_code: bool = True, keep: bool = True) -> list:
    """Run ``fn(*chunk)`` for every chunk on a Dask cluster; hand each result over as it completes.

    ``on_result(index, result)`` is called in this process, in completion
    order, once per chunk: the caller is the single writer of the study's
    database. ``progress`` is advanced by one per chunk (``progress.update(1)``,
    a tqdm bar). ``keep=False`` returns an empty list: the results then live
    only where ``on_result`` puts them (a long study's rows held once). The
    other parameters, the errors and the failure rules are those of
    :func:`iter_chunks`.

    Returns
    -------
    list
        The results in the order of ``chunks`` (when every chunk finished), or ``[]`` for ``keep=False``.

    Examples
    --------
    >>> from underwalk.studies.distributed import run_chunks, simulate_points
    >>> chunks = [("thesis-lagrange4", [(dq1, 100.0)]) for dq1 in (1.0, 1.5)]
    >>> out = run_chunks(simulate_points, chunks, workers=2)   # doctest: +SKIP
    >>> out[0][0][0]                                            # doctest: +SKIP
    'foot_strike'
    """
    if progress is not None and not callable(getattr(progress, "update", None)):
        raise TypeError(f"progress = {progress!r}: must have an update(n) method (a tqdm bar) or be None")
    chunks = _check_chunks(chunks)
    results: list = [None] * len(chunks) if keep else []
    for i, result in iter_chunks(fn, chunks, scheduler=scheduler, workers=workers, retries=retries,
                                 connect_timeout=connect_timeout, wait_timeout=wait_timeout, warm_first=warm_first,
                                 same_code=same_code):
        if keep:
            results[i] = result
        if on_result is not None:
            on_result(i, result)
        if progress is not None:
            progress.update(1)
    return results


def simulate_points(scenario: str, points: Sequence[tuple[float, float]]) -> list[tuple[str, float, tuple[float, ...]]]:
    """A reference chunk function: simulate a shipped or file scenario at ``(dq1, gain)`` points.

    Used by the tests (the cluster's results against this process's, bit for
    bit) and by the overhead measurement in docs/studies.md.

    Parameters
    ----------
    scenario : str
        A shipped scenario name or a scenario file path readable on the worker.
    points : sequence of (float, float)
        ``(dq1 [rad/s], gain)`` per run.

    Returns
    -------
    list of (str, float, tuple of float)
        Per point: the status, ``t_end`` [s] and the final state ``x = [q, dq]`` (rad, rad/s).
    """
    from ..scenario import load_scenario

    sc = load_scenario(scenario)
    out = []
    for dq1, gain in points:
        r = sc.run(dq1=float(dq1), gain=float(gain))
        out.append((str(r.status), float(r.t_end), tuple(float(v) for v in r.x[:, -1])))
    return out
