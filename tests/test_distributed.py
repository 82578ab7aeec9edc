"""Studies on a Dask cluster (underwalk.studies.distributed): the cluster's results are the local run's, bit for bit.

The clusters here are ``LocalCluster``s of two worker processes. Their workers
inherit this process's environment, so they use the same code cache
(``$UNDERWALK_CACHE_DIR``) as the local run, which goes first and warms it: the
workers then load the compiled simulator from disk (checked through numba's
cache counters) instead of compiling it again.

The chunk functions below are top-level functions of this module: workers
import it by name (this directory is on ``sys.path``, which spawned workers
inherit), as they import the study engine's function from underwalk.
"""

from __future__ import annotations

import collections
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from underwalk.errors import ConfigError, UnderwalkError
from underwalk.studies import distributed as D

distributed = pytest.importorskip("distributed")

SCENARIO = "thesis-lagrange4"
#: the thesis-lagrange4 grid of issue 11 (dq1 0.5..2 rad/s, gain 100 and 1000), two points per chunk
POINTS = [(0.5 + 0.25 * k, g) for k in range(7) for g in (100.0, 1000.0)]
CHUNKS = [(SCENARIO, POINTS[i:i + 2]) for i in range(0, len(POINTS), 2)]


# --- chunk functions run by the workers ------------------------------------------------------------------

def _compiled_counts() -> tuple[int, int]:
    """(signatures loaded from numba's disk cache, signatures compiled) over underwalk's compiled functions in this process."""
    from numba.core.dispatcher import Dispatcher

    hits = misses = 0
    for name, module in list(sys.modules.items()):
        if not name.startswith("underwalk") or module is None:
            continue
        for value in list(vars(module).values()):
            if isinstance(value, Dispatcher) and value.signatures:
                hits += sum(value.stats.cache_hits.values())
                misses += sum(value.stats.cache_misses.values())
    return hits, misses


def probe(scenario: str, points: list) -> dict:
    """The real simulation (``simulate_points``) and what the worker process that ran it looks like."""
    from underwalk.model.codegen import cache_dir

    out = D.simulate_points(scenario, points)
    hits, misses = _compiled_counts()
    return {"runs": out, "pid": os.getpid(), "cache": str(cache_dir()), "hits": hits, "misses": misses,
            "numba_threads": os.environ.get("NUMBA_NUM_THREADS")}


def square_or_fail(i: int, sleep: float = 0.0) -> int:
    """``i * i``, after ``sleep`` seconds; chunk 3 raises."""
    time.sleep(sleep)
    if i == 3:
        raise ValueError(f"chunk {i} is broken on purpose")
    return i * i


def die_once(marker: str, i: int) -> int:
    """Kill the worker process the first time (no marker file yet), return ``i`` afterwards."""
    path = Path(marker)
    if not path.exists():
        path.write_text(str(os.getpid()))
        os._exit(1)              # the worker dies mid-task, as in a crash or an out-of-memory kill
    return i


# --- fixtures ----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def local_runs():
    """The local run of the grid; warms the code cache the workers share with this process."""
    return [D.simulate_points(*chunk) for chunk in CHUNKS]


@pytest.fixture(scope="module")
def scheduler():
    """A running two-worker LocalCluster's address, for the ``scheduler=`` path."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                  silence_logs=50) as cluster:
        yield cluster.scheduler_address


def _free_port() -> int:
    """A port nothing listens on (bound, then closed)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- the cluster equals the local run -----------------------------------------------------------------

def test_two_workers_equal_the_local_run_bit_for_bit(local_runs):
    arrived = collections.Counter()
    order = []

    class Bar:
        n = 0

        def update(self, k):
            self.n += k

    bar = Bar()

    def on_result(i, result):
        arrived[i] += 1
        order.append(i)

    out = D.run_chunks(probe, CHUNKS, workers=2, on_result=on_result, progress=bar)
    assert [r["runs"] for r in out] == local_runs          # float ==: bit for bit, no tolerance
    flat = [run for chunk in local_runs for run in chunk]
    assert len(flat) == len(POINTS) and {s for s, _, _ in flat} == {"foot_strike"}   # real steps, not errors
    assert all(t > 0 and len(x) == 8 for _, t, x in flat)
    assert arrived == {i: 1 for i in range(len(CHUNKS))}, arrived         # every index once, in any order
    assert sorted(order) == list(range(len(CHUNKS))) and bar.n == len(CHUNKS)
    from underwalk.model.codegen import cache_dir

    pids = {r["pid"] for r in out}
    assert os.getpid() not in pids                                        # ran in the worker processes
    assert {r["cache"] for r in out} == {str(cache_dir())}                # the workers' own cache: ours
    # the local run warmed the cache: the workers loaded every compiled function from disk, compiled none
    assert all(r["misses"] == 0 and r["hits"] > 0 for r in out), [(r["hits"], r["misses"]) for r in out]
    if "NUMBA_NUM_THREADS" not in os.environ:   # numba's threads shared out between the two processes
        assert {r["numba_threads"] for r in out} == {str(max(1, (os.cpu_count() or 1) // 2))}


def test_a_running_scheduler_gives_the_same_results(scheduler, local_runs):
    out = D.run_chunks(D.simulate_points, CHUNKS, scheduler=scheduler, warm_first=False)
    assert out == local_runs
    got = dict(D.iter_chunks(D.simulate_points, CHUNKS[:3], scheduler=scheduler))
    assert got == dict(enumerate(local_runs[:3]))
    kept = {}
    assert D.run_chunks(D.simulate_points, CHUNKS[:2], scheduler=scheduler, keep=False, on_result=kept.__setitem__) == []
    assert kept == dict(enumerate(local_runs[:2]))


def _our_tasks(address: str) -> list:
    """Keys of underwalk chunks the scheduler still holds."""
    with distributed.Client(address, timeout=10, set_as_default=False) as client:
        return client.run_on_scheduler(lambda dask_scheduler: [str(k) for k in dask_scheduler.tasks
                                                               if "underwalk-chunk" in str(k)])


def test_stopping_early_leaves_nothing_on_the_scheduler(scheduler):
    it = D.iter_chunks(square_or_fail, [(0,)] + [(1, 1.5)] * 3, scheduler=scheduler)
    for index, result in it:
        assert (index, result) == (0, 0)
        break
    it.close()                               # what a for loop's break leaves to the garbage collector, at once
    deadline = time.monotonic() + 10         # the scheduler forgets released tasks within its next cycles
    while _our_tasks(scheduler) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _our_tasks(scheduler) == []       # the pending chunks cancelled, the fetched ones released


# --- failures ----------------------------------------------------------------------------------------------

def test_a_raising_chunk_names_its_index_and_the_error_after_handing_over_the_rest(scheduler):
    chunks = [(0,), (1,), (2,), (3, 0.3), (4, 2.0), (5, 2.0)]
    seen = collections.Counter()
    with pytest.raises(D.ChunkError) as info:
        D.run_chunks(square_or_fail, chunks, scheduler=scheduler,
                     on_result=lambda i, r: seen.update({(i, r): 1}))
    err = info.value
    msg = str(err)
    assert isinstance(err, UnderwalkError) and err.index == 3
    assert "chunk 3 of 6 failed on a worker (after 1 retry): ValueError: chunk 3 is broken on purpose" in msg, msg
    assert "square_or_fail" in msg                                   # where on the worker it raised
    # chunks 0-2 take no time, chunk 3 fails after two 0.3 s attempts: all three were handed over, once each
    assert {i for i, _ in seen} >= {0, 1, 2} and 3 not in {i for i, _ in seen}
    assert all(n == 1 and r == i * i for (i, r), n in seen.items())
    assert err.handed == len(seen)


def test_a_lost_worker_is_replaced_and_its_chunk_rerun(scheduler, tmp_path):
    marker = tmp_path / "died"
    chunks = [(str(marker), i) for i in range(4)]
    arrived = collections.Counter()
    out = D.run_chunks(die_once, chunks, scheduler=scheduler, on_result=lambda i, r: arrived.update([i]),
                       wait_timeout=60)
    assert marker.exists()                       # a worker did die running chunk 0
    assert out == [0, 1, 2, 3] and arrived == {0: 1, 1: 1, 2: 1, 3: 1}


def die_always(i: int) -> int:
    """Kill the worker process running it, every time."""
    os._exit(1)


def test_a_chunk_that_kills_every_worker_is_reported(tmp_path):
    import dask

    # the scheduler gives up on a task after allowed-failures + 1 worker deaths; 0 keeps the test to one death
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with pytest.raises(D.ChunkError, match=r"chunk 0 of 2: the worker running it died 1 time \(the scheduler's"
                                               r" distributed.scheduler.allowed-failures \+ 1\)") as info:
            D.run_chunks(die_always, [(0,), (1,)], workers=1, wait_timeout=60)
    assert info.value.index == 0 and info.value.handed == 0 and "last worker: tcp://127.0.0.1:" in str(info.value)


def test_no_chunk_finishing_within_the_wait_timeout_is_one_error(scheduler):
    start = time.monotonic()
    with pytest.raises(D.ClusterError, match=r"no chunk finished within 0.5 s \(0 of 1 done\)"):
        D.run_chunks(square_or_fail, [(0, 3.0)], scheduler=scheduler, wait_timeout=0.5)
    assert time.monotonic() - start < 3.0       # the wait, not the 3 s chunk


def test_an_unreachable_scheduler_fails_within_the_timeout():
    address = f"tcp://127.0.0.1:{_free_port()}"
    start = time.monotonic()
    with pytest.raises(D.ClusterError) as info:
        D.run_chunks(square_or_fail, [(0,)], scheduler=address, connect_timeout=2)
    elapsed = time.monotonic() - start
    assert f"--scheduler {address}: no Dask scheduler answered there within 2 s" in str(info.value)
    # dask retries the connection until the timeout, then gives up; 3 s margin for its back-off and our close
    assert elapsed < 5.0, elapsed


# --- bad inputs ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("value, fragment", [
    (0, "must be at least 1"), (-2, "must be at least 1"), (2.5, "whole number"), (True, "whole number"),
    ("2", "whole number"), (10**6, "cores of this machine"),
])
def test_bad_workers_name_the_flag(value, fragment):
    with pytest.raises(ConfigError, match="--workers") as info:
        D.run_chunks(square_or_fail, [(0,)], workers=value)
    assert fragment in str(info.value)


@pytest.mark.parametrize("address, fragment", [
    ("", "not a scheduler address"), ("localhost", "no port"), ("http://host:8786", "unknown protocol 'http'"),
    ("tcp://:8786", "no host"), ("tcp://host:99999", "not a scheduler address"), ("tcp://host:port", "not a scheduler"),
    ("tcp://host:8786/status", "no path"), (8786, "not a scheduler address"),
])
def test_malformed_addresses_name_the_flag(address, fragment):
    with pytest.raises(ConfigError, match="--scheduler") as info:
        D.run_chunks(square_or_fail, [(0,)], scheduler=address)
    assert fragment in str(info.value)


def test_addresses_accepted():
    assert D.check_scheduler("10.0.0.5:8786") == "tcp://10.0.0.5:8786"
    assert D.check_scheduler("tls://node-7.cluster:8786") == "tls://node-7.cluster:8786"
    assert D.check_scheduler(" tcp://[::1]:8786 ") == "tcp://[::1]:8786"


def test_one_of_scheduler_and_workers():
    with pytest.raises(ConfigError, match="--scheduler ADDRESS .* or --workers N"):
        D.run_chunks(square_or_fail, [(0,)])
    with pytest.raises(ConfigError, match="give one"):
        D.run_chunks(square_or_fail, [(0,)], scheduler="tcp://h:1", workers=2)


def test_code_travels_by_name_only():
    with pytest.raises(TypeError, match="top-level function"):
        D.run_chunks(lambda x: x, [(0,)], workers=1)

    def nested(x):
        return x

    with pytest.raises(TypeError, match="not a lambda, a nested function"):
        D.run_chunks(nested, [(0,)], workers=1)
    with pytest.raises(TypeError, match=r"chunks\[1\] is a list"):
        D.run_chunks(square_or_fail, [(0,), [1]], workers=1)
    assert D.run_chunks(square_or_fail, [], workers=1) == []           # nothing to do starts no cluster


def test_without_dask_the_module_imports_and_says_what_to_install():
    code = ("import sys\n"
            "sys.modules['dask'] = sys.modules['distributed'] = None\n"   # import dask / distributed -> ImportError
            "from underwalk.studies import distributed as D\n"
            "from underwalk.errors import UnderwalkError\n"
            "try:\n"
            "    D.run_chunks(D.simulate_points, [('thesis-lagrange4', [])], workers=1)\n"
            "except UnderwalkError as exc:\n"
            "    print(exc)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "pip install 'underwalk[cluster]'" in out.stdout, out.stdout


@pytest.mark.slow
def test_a_cold_cache_is_compiled_once_not_once_per_worker(tmp_path, monkeypatch):
    """With ``warm_first`` one worker compiles into the empty cache and the other loads from it (40-80 s)."""
    monkeypatch.setenv("UNDERWALK_CACHE_DIR", str(tmp_path / "cache"))
    chunks = [(SCENARIO, [p]) for p in POINTS[:8]]
    out = D.run_chunks(probe, chunks, workers=2)
    first = {}
    for r in out:       # the first chunk each worker ran shows what its process compiled
        first.setdefault(r["pid"], r)
    compiled = [pid for pid, r in first.items() if r["misses"] > 0]
    assert len(first) == 2 and len(compiled) == 1, [(r["hits"], r["misses"]) for r in first.values()]


def test_a_worker_with_other_code_fails_instead_of_writing_under_our_keys(scheduler, monkeypatch):
    # the caller pretends to run other code: its hash no longer matches the workers' (the same checkout)
    monkeypatch.setattr(D, "_code_hash", lambda: "0" * 16)
    with pytest.raises(D.ChunkError, match="this worker runs other underwalk code than the caller") as info:
        D.run_chunks(square_or_fail, [(0,), (1,)], scheduler=scheduler)
    assert "0000000000000000 in the caller" in str(info.value) and info.value.index == 0
    monkeypatch.undo()
    assert D.run_chunks(square_or_fail, [(0,), (1,)], scheduler=scheduler) == [0, 1]


def test_ctrl_c_closes_the_local_cluster(tmp_path):
    """SIGINT while chunks run: the caller stops within seconds and no worker process is left."""
    import signal

    script = tmp_path / "study.py"
    script.write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from test_distributed import square_or_fail\n"
        "from underwalk.studies import distributed as D\n"
        "if __name__ == '__main__':\n"
        "    D.run_chunks(square_or_fail, [(0,)] + [(1, 60.0)] * 4, workers=2,\n"
        "                 on_result=lambda i, r: print('got', i, flush=True))\n")
    # a child of a background job may start with SIGINT ignored: give it the default, as a terminal would
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        import select

        assert select.select([proc.stdout], [], [], 60)[0], "no chunk finished within 60 s"   # bounded wait
        assert proc.stdout.readline().strip() == "got 0"         # the cluster runs, the 60 s chunks are out
        kids = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
        assert len(kids) >= 2                                     # the two worker processes
        proc.send_signal(signal.SIGINT)
        start = time.monotonic()
        assert proc.wait(timeout=40) != 0
        assert time.monotonic() - start < 40                      # not the 60 s of the chunks
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    deadline = time.monotonic() + 10            # the cluster's close ends its processes; the OS reaps them
    while any(Path(f"/proc/{k}").exists() for k in kids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [k for k in kids if Path(f"/proc/{k}").exists()], "worker processes left after Ctrl-C"
