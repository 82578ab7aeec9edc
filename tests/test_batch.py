"""The batch API (underwalk.studies.batch): many runs in one compiled call equal the single runs bit for bit.

A batch run goes through the same compiled phase with the same settings as
:meth:`Scenario.run`, stores the same points and computes its metrics with the
same compiled functions, so equality is exact (no tolerance): any difference
would mean the batch simulates something else.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from underwalk.errors import ConfigError
from underwalk.scenario import load_scenario
from underwalk.studies.batch import METRICS, prepare_points, run_batch


def _same(a, b) -> bool:
    if a is None or b is None:
        return (a is None or (isinstance(a, float) and math.isnan(a))) and \
            (b is None or (isinstance(b, float) and math.isnan(b)))
    return a == b or (math.isnan(a) and math.isnan(b))


def _check_equal(res, r, single):
    sm = single.summary()
    assert res.status[r] == sm["status"]
    assert res.message[r] == sm["message"]
    assert np.array_equal(res.x_end[r], single.x[:, -1])
    for name in ("t_end", "step_length", "effort", "min_clearance", "misalignment_max"):
        assert _same(float(getattr(res, name)[r]), sm[name]), (r, name, getattr(res, name)[r], sm[name])
    assert res.peak_torque[r] == max(sm["peak_torque"].values())
    assert res.peak_velocity[r] == max(sm["peak_velocity"].values())
    assert res.nfev[r] == single.stats["nfev"]
    assert np.array_equal(res.peak_torques[r], np.array(list(sm["peak_torque"].values())))
    assert np.array_equal(res.final_error[r], np.array(list(sm["final_error"].values())))


def test_batch_equals_single_runs_bit_for_bit():
    # the thesis grid's corners and middle, both gains, and values that end otherwise: a scuff
    # (the hip swung back fast), a time limit, another strike distance, another method, pole placement
    sc = load_scenario("thesis-lagrange4")
    points = [{"dq1": d, "gain": g} for g in (100.0, 1000.0) for d in (0.5, 1.25, 2.0)]
    points += [{"dq1": 1.0, "initial.dq[1]": -40.0}, {"dq1": 1.5, "t_max": 0.05},
               {"dq1": 1.5, "stop.strike_distance": 0.08}, {"dq1": 1.0, "run.method": "DOP853"},
               {"control.omega": 30.0, "dq1": 1.2}]
    res = run_batch(sc, points)
    assert len(res) == len(points)
    statuses = set(res.status)
    assert {"foot_strike", "scuff", "time_limit"} <= statuses, statuses
    for r, p in enumerate(points):
        from underwalk.scenario import Scenario
        from underwalk.studies.sampling import apply

        single = Scenario(apply(sc.data, p, sc.source), sc.source).run()
        _check_equal(res, r, single)


def test_batch_order_and_grouping_do_not_change_results():
    # the same points shuffled and repeated: every run's numbers are its own (threads share nothing)
    sc = load_scenario("thesis-lagrange4")
    points = [{"dq1": d, "gain": g} for g in (100.0, 1000.0) for d in np.linspace(0.6, 1.9, 6)]
    a = run_batch(sc, points)
    rng = np.random.default_rng(3)
    order = rng.permutation(len(points))
    b = run_batch(sc, [points[i] for i in order] * 2)
    for j, i in enumerate(list(order) * 2):
        assert b.status[j] == a.status[i]
        assert np.array_equal(b.x_end[j], a.x_end[i])
        assert b.effort[j] == a.effort[i]


def test_frame_has_inputs_status_and_metrics():
    res = run_batch("thesis-lagrange4", [{"dq1": 1.0}, {"dq1": 1.5, "gain": 1000.0}])
    df = res.frame()
    assert list(df["dq1"]) == [1.0, 1.5]
    assert df["gain"].isna().tolist() == [True, False]
    assert set(METRICS) <= set(df.columns)
    assert list(df["status"]) == list(res.status)
    rows = res.rows()
    assert rows[1]["inputs"] == {"dq1": 1.5, "gain": 1000.0} and rows[1]["status"] == res.status[1]


def test_points_sharing_a_simulator_are_grouped():
    pr = prepare_points("thesis-lagrange4", [{"dq1": d} for d in (1.0, 1.2, 1.4)] + [{"gain": 1000.0}])
    assert len({p.group for p in pr}) == 2
    assert pr[0].sim is pr[1].sim is pr[2].sim and pr[3].sim is not pr[0].sim


def test_bad_point_and_unsupported_scenario_messages():
    with pytest.raises(ConfigError, match=r"control\.gain.*-5"):
        run_batch("thesis-lagrange4", [{"dq1": 1.0}, {"gain": -5.0}])
    with pytest.raises(ConfigError, match="embedding.*one at a time"):
        run_batch("thesis-embedding", [{}])
    with pytest.raises(ConfigError, match="no points"):
        run_batch("thesis-lagrange4", [])


def test_a_start_below_hip_min_is_a_fall_at_once_in_both_paths():
    # the hip of (4.27) is 0.505 m high: hip_min = 0.75 m is violated at the start (it used to go unnoticed:
    # the guard only fired on a crossing from above)
    from underwalk.scenario import Scenario
    from underwalk.studies.sampling import apply

    sc = load_scenario("thesis-lagrange4")
    point = {"stop.hip_min": 0.75}
    single = Scenario(apply(sc.data, point, sc.source), sc.source).run()
    assert single.status == "fall" and single.t_end == 0.0
    assert "hip dropped below hip_min = 0.75 m" in single.message
    res = run_batch(sc, [point, {"stop.hip_min": 0.3}])
    assert list(res.status) == ["fall", "foot_strike"]
    _check_equal(res, 0, single)


def test_every_run_is_done_once_whatever_the_thread_count():
    # the threads take blocks of runs as they finish (batch_blocks): with one thread, with two, with fewer
    # runs than threads, and in an order where the costs alternate (gain fastest, as underwalk sweep orders a
    # grid), every run is filled with its own numbers (a run no thread took would keep status 0, "running")
    import numba

    sc = load_scenario("thesis-lagrange4")
    points = [{"dq1": d, "gain": g} for d in (0.7, 1.3, 1.8) for g in (100.0, 1000.0)][:5]
    ref = run_batch(sc, points)
    assert set(ref.status) == {"foot_strike"}
    old = numba.get_num_threads()
    try:
        for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(threads)
            for pts in (points, points[:1]):
                res = run_batch(sc, pts)
                for r in range(len(pts)):
                    assert res.status[r] == ref.status[r]
                    assert np.array_equal(res.x_end[r], ref.x_end[r])
                    assert res.nfev[r] == ref.nfev[r]
    finally:
        numba.set_num_threads(old)


@pytest.mark.parametrize("T", [1, 2, 3, 8])
def test_batch_blocks_hand_out_every_run_once(T):
    from underwalk.hybrid.phase import batch_blocks

    for R in (0, 1, 2, 5, 37, 602):
        take = batch_blocks(R, T)
        blocks = list(iter(take, None))
        assert take() is None                                   # and stays done
        assert [r for lo, hi in blocks for r in range(lo, hi)] == list(range(R))
        sizes = [hi - lo for lo, hi in blocks]
        assert all(s >= 1 for s in sizes)
        assert sizes == sorted(sizes, reverse=True)             # they shrink as the runs run out
        if R >= 16 * T:
            assert len(blocks) < R / 2                          # far fewer calls than runs


def test_batch_blocks_from_several_threads_at_once():
    import threading

    from underwalk.hybrid.phase import batch_blocks

    R, T = 5000, 4
    take = batch_blocks(R, T, smallest=1)
    got: list = []
    lock = threading.Lock()

    def work():
        mine = list(iter(take, None))
        with lock:
            got.extend(mine)
    threads = [threading.Thread(target=work) for _ in range(T)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert sorted(r for lo, hi in got for r in range(lo, hi)) == list(range(R))


def test_batch_blocks_refuse_bad_counts():
    from underwalk.errors import ParameterError
    from underwalk.hybrid.phase import batch_blocks

    for args in ((-1, 2), (10, 0), (10, 2, 0)):
        with pytest.raises(ParameterError, match="batch_blocks"):
            batch_blocks(*args)
