"""The realistic loop: sampled-data control, sensors, actuators, model error (underwalk.hybrid.sampled).

Laws checked: the zero-order hold converges to the continuous loop at first
order in T_s; between samples the applied torque is exactly the held one;
saturation above the peak command and quantization finer than round-off change
nothing; friction removes exactly the energy it dissipates (dE/dt = -b dq^2) and
the reflected rotor inertia adds its kinetic energy (conserved passive swing);
the velocity estimators against their defining formulas and scipy's lfilter;
the noise is its seed's; guard crossings at sample boundaries are neither lost
nor doubled.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import underwalk as uw
from underwalk.control import Passive
from underwalk.control.actuators import Actuator
from underwalk.control.sensors import Sensor, quantize
from underwalk.errors import ParameterError
from underwalk.hybrid import PhaseSimulator, Settings, stop_guards
from underwalk.hybrid.sampled import SampledPhase, perturbed_plant
from underwalk.model import contact
from underwalk.scenario import load_scenario
from underwalk.sim import StopRule
from underwalk.walking import walker_from_scenario


@pytest.fixture(scope="module")
def thesis():
    """The thesis-lagrange4 step: plant, controller, guards, settings, start, continuous run."""
    su = walker_from_scenario(load_scenario("thesis-lagrange4"), steps=1)
    w = su.walker
    cont = w.phase.run(su.q0, su.dq0, 0.25)
    assert cont.status == "foot_strike"
    return w, su.q0, su.dq0, cont


def _sampled(w, rate=1e-3, **kw):
    return SampledPhase(w.plant, w.controller, w.phase.guards, w.settings, slope=w.slope, rate=rate, **kw)


def test_high_rate_reproduces_continuous_at_first_order(thesis):
    w, q0, dq0, cont = thesis
    err = {}
    for rate in (1e-4, 1e-5):
        r = _sampled(w, rate).run(q0, dq0, 0.25)
        assert r.status == "foot_strike"
        err[rate] = (abs(r.t[-1] - cont.t[-1]), float(np.abs(r.x[:, -1] - cont.x[:, -1]).max()))
    # the zero-order hold is a first-order method: 10x smaller T_s, 10x smaller error (ratio within 8..12.5,
    # the integrator's own error ~1e-9 is far below); at 1e-5 s the strike is within 1e-4 s (measured 5.7e-6)
    for i in range(2):
        ratio = err[1e-4][i] / err[1e-5][i]
        assert 8.0 < ratio < 12.5, (i, err)
    assert err[1e-5][0] < 1e-4 and err[1e-5][1] < 1e-2


def test_zero_order_hold_is_visible_in_the_torque_trace(thesis):
    w, q0, dq0, _ = thesis
    T_s = 1e-3
    r = _sampled(w, T_s).run(q0, dq0, 0.25)
    K = r.samples.size
    assert K == math.ceil((r.t[-1] - r.t[0]) / T_s)      # one sample per started interval
    # each sample's command is the controller at the true state (ideal sensor), bit for bit
    for k in (0, K // 2, K - 1):
        tau = w.controller(r.samples[k], r.q_est[:, k], r.dq_true[:, k])
        assert np.array_equal(tau, r.tau_cmd[:, k])
    # between two samples the applied torque is exactly the held one (no friction here)
    for k in range(K):
        hi = r.samples[k + 1] if k + 1 < K else np.inf
        inside = (r.t > r.samples[k]) & (r.t < hi)
        assert np.all(r.tau[:, inside] == r.tau_motor[:, [k]])
    # and it jumps at the samples: each inner sample instant is stored twice, with the old and the new torque
    for k in range(1, K):
        at = np.flatnonzero(r.t == r.samples[k])
        assert at.size == 2
        assert np.array_equal(r.tau[:, at[0]], r.tau_motor[:, k - 1])
        assert np.array_equal(r.tau[:, at[1]], r.tau_motor[:, k])
    assert np.any(r.tau_motor[:, 1:] != r.tau_motor[:, :-1])


def test_delay_of_one_sample_shifts_the_applied_torque(thesis):
    w, q0, dq0, _ = thesis
    r = _sampled(w, 1e-3, delay_samples=1).run(q0, dq0, 0.25)
    assert np.array_equal(r.tau_motor[:, 1:], r.tau_cmd[:, :-1])
    assert np.array_equal(r.tau_motor[:, 0], r.tau_cmd[:, 0])


def test_saturation_changes_what_it_should_and_nothing_else(thesis):
    w, q0, dq0, _ = thesis
    ideal = _sampled(w).run(q0, dq0, 0.25)
    peak = np.abs(ideal.tau_cmd).max(axis=1)
    # a limit above the peak command: bit for bit the ideal run
    above = _sampled(w, actuator=Actuator(w.plant.m, max_torque=peak * 1.001)).run(q0, dq0, 0.25)
    assert np.array_equal(above.x, ideal.x) and np.array_equal(above.t, ideal.t)
    assert above.saturated_samples == 0
    # a limit below it: the motor torque is the clipped command, it never exceeds the limit, and it counts
    lim = 0.5 * peak
    sat = _sampled(w, actuator=Actuator(w.plant.m, max_torque=lim)).run(q0, dq0, 0.25)
    assert np.array_equal(sat.tau_motor, np.clip(sat.tau_cmd, -lim[:, None], lim[:, None]))
    assert np.all(np.abs(sat.tau) <= lim[:, None])
    n_sat = int(np.any(np.abs(sat.tau_cmd) > lim[:, None], axis=0).sum())
    assert sat.saturated_samples == n_sat > 0
    # the samples before the first clipped one are the ideal run's, bit for bit
    first = int(np.flatnonzero(np.any(sat.saturated, axis=0))[0])
    assert np.array_equal(sat.tau_cmd[:, :first + 1], ideal.tau_cmd[:, :first + 1])


def test_quantization_changes_what_it_should_and_nothing_else(thesis):
    w, q0, dq0, _ = thesis
    n = w.plant.n
    ideal = _sampled(w).run(q0, dq0, 0.25)
    fine = _sampled(w, sensor=Sensor(n, counts=2.0 ** 40)).run(q0, dq0, 0.25)
    # 2^40 counts: q_est within Delta/2 = 2.9e-12 rad of q; through gains ~1e2-1e3 and the step's sensitivity
    # the end state moves by < 1e-7 (measured below 1e-8), and the status and the event are the same
    assert fine.status == ideal.status
    assert np.all(np.abs(fine.q_est - fine.x[:n, np.searchsorted(fine.t, fine.samples)]) <= math.pi / 2 ** 40 * 1.01)
    assert np.abs(fine.x[:, -1] - ideal.x[:, -1]).max() < 1e-7
    coarse = _sampled(w, sensor=Sensor(n, counts=1024)).run(q0, dq0, 0.25)
    delta = 2 * math.pi / 1024
    ratio = coarse.q_est / delta
    assert np.allclose(ratio, np.round(ratio), rtol=0, atol=1e-9)      # on the encoder grid
    q_true = coarse.x[:n, np.searchsorted(coarse.t, coarse.samples)]
    assert np.all(np.abs(coarse.q_est - q_true) <= delta / 2 * (1 + 1e-12))
    assert np.array_equal(coarse.dq_est, coarse.dq_true)                  # "true" velocity: untouched
    assert np.abs(coarse.x[:, -1] - ideal.x[:, -1]).max() > 1e-6          # and it does act


def test_noise_is_reproducible_from_its_seed(thesis):
    w, q0, dq0, _ = thesis
    n = w.plant.n

    def run(seed):
        return _sampled(w, sensor=Sensor(n, noise_std=1e-3, seed=seed)).run(q0, dq0, 0.25)

    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.q_est, b.q_est)
    assert not np.array_equal(a.q_est, c.q_est)
    # the noise itself: q_est - q at the samples has the given std (3 standard errors of a std estimate)
    e = (a.q_est - a.x[:n, np.searchsorted(a.t, a.samples)]).ravel()
    assert abs(e.std() / 1e-3 - 1) < 3 / math.sqrt(2 * e.size)


def test_velocity_estimators_against_their_definitions():
    T = 1e-3
    n = 2
    v = np.array([0.7, -1.3])
    q0 = np.array([0.1, 0.2])
    t = np.arange(1, 200) * T
    # a straight line: backward and five-point are exact, the filters (DC gain 1, started at steady state) too
    for est in ("backward", "five_point", "lowpass", "butterworth"):
        s = Sensor(n, estimator=est, cutoff=40.0, order=3)
        s.reset(q0, v, T)
        for tk in t:
            _, dqe = s.measure(q0 + v * tk, v)
        # round-off of differences of q over T: ~1e-16 / 1e-3 amplified by the filters' coefficient sums
        assert np.allclose(dqe, v, rtol=0, atol=1e-9), est
    # a parabola q = a t^2 / 2: backward gives the velocity at t - T/2, five-point at t - 2T (exactly)
    a = np.array([3.0, -2.0])
    for est, lag in (("backward", T / 2), ("five_point", 2 * T)):
        s = Sensor(n, estimator=est)
        s.reset(np.zeros(n), np.zeros(n), T)
        for k in range(1, 50):
            _, dqe = s.measure(0.5 * a * (k * T) ** 2, a * k * T)
        assert np.allclose(dqe, a * (49 * T - lag), rtol=1e-9, atol=0), est
    # the Butterworth filter sample by sample equals scipy.signal.lfilter on the whole sequence
    from scipy.signal import butter, lfilter, lfilter_zi

    rng = np.random.default_rng(0)
    qs = np.cumsum(rng.standard_normal((300, n)) * 1e-3, axis=0)
    s = Sensor(n, estimator="butterworth", cutoff=60.0, order=4)
    s.reset(qs[0], np.zeros(n), T)
    out = np.array([s.measure(q, None)[1] for q in qs[1:]])
    bd = np.diff(qs, axis=0) / T
    b, aa = butter(4, 60.0, fs=1 / T)
    ref = lfilter(b, aa, bd, axis=0, zi=np.outer(lfilter_zi(b, aa), np.zeros(n)))[0]
    # the same recursion in another operation order: agreement to round-off of values ~1
    assert np.allclose(out, ref, rtol=0, atol=1e-10)
    with pytest.raises(ParameterError, match="Nyquist"):
        Sensor(n, estimator="butterworth", cutoff=600.0).reset(q0, v, T)
    assert np.array_equal(quantize(np.array([0.0, 1.0]), np.array([4.0, 4.0])), [0.0, math.pi / 2])


def test_friction_dissipates_and_rotor_inertia_stores_energy():
    ctu = uw.robots.four_link_ctu()
    q0 = np.array([0.2, 2.9, -0.3, 0.4])
    dq0 = np.array([1.0, -2.0, 0.5, 1.5])
    s = Settings(rtol=1e-11, atol=1e-11, max_step=1e-3)
    act = list(ctu.actuated_indices)
    b = np.array([0.05, 0.1, 0.02])
    ph = SampledPhase(ctu, Passive(ctu), [], s, rate=1e-2, actuator=Actuator(ctu.m, viscous=b))
    r = ph.run(q0, dq0, 0.3)
    assert r.status == "time_limit"
    E = np.array([ctu.total_energy(r.x[:4, j], r.x[4:, j]) for j in range(r.t.size)])
    # dE/dt = tau . dq_a = -sum b dq_a^2; integrated by the trapezoid on the stored points (max_step 1e-3 s:
    # trapezoid error ~ dt^2/12 * |P''| * t ~ 1e-7 of the energy lost, 1e-5 relative with margin)
    P = -(b[:, None] * r.x[4:][act] ** 2).sum(axis=0)
    u, i = np.unique(r.t, return_index=True)
    lost = np.sum(0.5 * (P[i][1:] + P[i][:-1]) * np.diff(u))
    assert lost < 0
    assert abs((E[-1] - E[0]) - lost) < 1e-5 * abs(lost)
    # rotor inertia, no friction: K + P + 1/2 sum G^2 J dq_a^2 is conserved (tolerance as the passive swing test)
    G, J = np.array([50.0, 50.0, 50.0]), np.array([1e-5, 2e-5, 1e-5])
    ph = SampledPhase(ctu, Passive(ctu), [], s, rate=1e-2, actuator=Actuator(ctu.m, gear_ratio=G, rotor_inertia=J))
    r = ph.run(q0, dq0, 0.3)
    Er = np.array([ctu.total_energy(r.x[:4, j], r.x[4:, j]) + 0.5 * np.sum(G ** 2 * J * r.x[4:][act, j] ** 2)
                   for j in range(r.t.size)])
    scale = abs(ctu.kinetic_energy(q0, dq0)) + abs(ctu.potential_energy(q0))
    assert np.max(np.abs(Er - Er[0])) < 1e-8 * scale
    E0 = np.array([ctu.total_energy(r.x[:4, j], r.x[4:, j]) for j in range(r.t.size)])
    assert np.max(np.abs(E0 - E0[0])) > 1e-4 * scale      # the rotor's share does move


def test_guard_crossings_at_sample_boundaries_are_neither_lost_nor_doubled():
    cg = uw.robots.compass_gait()
    stop = StopRule(strike_distance=0.05, scuff="continue", hip_min=0.5)
    guards = stop_guards(cg, stop)
    s = Settings(rtol=1e-11, atol=1e-11, max_step=1e-2)
    slope = 0.0525
    # the second step's start (post-impact): the swing foot passes below the ground at mid-stance
    first = PhaseSimulator(cg, Passive(cg), guards, s, slope=slope).run([0.0, math.pi], [0.4, -2.4], 2.0)
    assert first.status == "foot_strike"
    n = cg.n
    imp = contact.impact(cg, first.x[:n, -1], first.x[n:, -1], slope=slope)
    q0, dq0 = contact.relabel(cg, first.x[:n, -1], imp.dq)
    cont = PhaseSimulator(cg, Passive(cg), guards, s, slope=slope).run(q0, dq0, 2.0)
    names = [e[0] for e in cont.events]
    # (the foot rises, crosses the ground at mid-stance, comes back up, and strikes)
    assert "scuff" in names and names[-1] == "foot_strike" and "scuff_end" in names, names
    for t_edge in [e[1] for e in cont.events if e[1] > 1e-3]:     # every later crossing and the stopping one
        for k in (37, 100):
            for fudge in (1 - 1e-13, 1.0, 1 + 1e-13):
                rate = t_edge / k * fudge     # the crossing at (or a hair either side of) the k-th sample
                r = SampledPhase(cg, Passive(cg), guards, s, slope=slope, rate=rate).run(q0, dq0, 2.0)
                assert [e[0] for e in r.events] == names, (t_edge, k, fudge, r.events)
                # the event times agree with the continuous run to the integrators' accuracy (rtol 1e-11)
                for e, ec in zip(r.events, cont.events):
                    assert abs(e[1] - ec[1]) < 1e-8
                assert r.status == "foot_strike"
    # a start behind the strike window with the foot below the ground: the start check records a scuff at t = 0;
    # it belongs to the first interval only (kept there, not repeated at every later sample while below)
    q_bad = np.array([-0.1, math.pi + 0.15])
    assert cg.foot_position(q_bad)[0] < 0 and cg.foot_position(q_bad)[1] < 0
    c0 = PhaseSimulator(cg, Passive(cg), guards, s, slope=slope).run(q_bad, dq0, 2.0)
    assert c0.events[0][:2] == ("scuff", 0.0)
    r0 = SampledPhase(cg, Passive(cg), guards, s, slope=slope, rate=1e-3).run(q_bad, dq0, 2.0)
    assert [e[0] for e in r0.events] == [e[0] for e in c0.events] and r0.events[0][1] == 0.0
    assert r0.status == c0.status


def test_perturbed_plant():
    ctu = uw.robots.four_link_ctu()
    assert perturbed_plant(ctu, 0.0, 3) is ctu
    p1 = perturbed_plant(ctu, 0.05, 3)
    p2 = perturbed_plant(ctu, 0.05, 3)
    assert np.array_equal(p1.p, p2.p) and not np.array_equal(p1.p, ctu.p)
    assert contact.is_symmetric(p1)
    for a, b in zip(p1.params.links, ctu.params.links):
        for attr in ("length", "mass", "inertia"):
            assert abs(getattr(a, attr) / getattr(b, attr) - 1) <= 0.05 * (1 + 1e-12)
    assert not np.array_equal(perturbed_plant(ctu, 0.05, 4).p, p1.p)
    with pytest.raises(ParameterError, match="plant_error"):
        perturbed_plant(ctu, 1.5)
    # a tree: the legs (the path from foot to foot) stay mirror images, the torso gets its own error, and the
    # tree, actuation and motor map are kept
    for name in ("rabbit", "three-link-walker"):
        m = uw.robots.get(name)
        p = perturbed_plant(m, 0.05, 3)
        assert contact.is_symmetric(p), name
        P, P0 = p.params, m.params
        assert (P.parents, P.swing, P.actuated, P.motor_against) == (P0.parents, P0.swing, P0.actuated, P0.motor_against)
        assert np.array_equal(p.input_matrix(), m.input_matrix())
        off = sorted(set(range(P.n)) - set(P.path()))
        assert off and all(P.links[j] != P0.links[j] for j in off)
        assert all(abs(P.links[j].mass / P0.links[j].mass - 1) <= 0.05 * (1 + 1e-12) for j in range(P.n))


def test_bad_settings_are_named():
    ctu = uw.robots.four_link_ctu()
    with pytest.raises(ParameterError, match="rate"):
        SampledPhase(ctu, Passive(ctu), [], rate=1000.0)
    with pytest.raises(ParameterError, match="rate"):
        SampledPhase(ctu, Passive(ctu), [], rate=1e-9)
    with pytest.raises(ParameterError, match="delay_samples"):
        SampledPhase(ctu, Passive(ctu), [], delay_samples=2)
    with pytest.raises(ParameterError, match="max_torque"):
        Actuator(3, max_torque=[1.0, -1.0, 1.0])
    with pytest.raises(ParameterError, match="counts"):
        Sensor(4, counts=[8192, 8192])
    with pytest.raises(ParameterError, match="estimator"):
        Sensor(4, estimator="kalman")


# --- the scenario table and the command line

def test_scenario_realloop_table_and_model_error_zero():
    from underwalk.errors import ConfigError
    from underwalk.hybrid.sampled import SampledPhase as SP

    sc = load_scenario("compass-gait")
    base = walker_from_scenario(sc, steps=2, realloop={"rate": 2e-3})
    assert isinstance(base.walker.phase, SP) and base.walker.phase.period == 2e-3
    a = base.run()
    # plant error 0 is the nominal plant: the same walk, bit for bit
    zero = walker_from_scenario(sc.with_changes(realloop={"rate": 2e-3, "plant_error": 0.0, "seed": 5}), steps=2).run()
    assert np.array_equal(a.q, zero.q) and np.array_equal(a.t, zero.t)
    # an error: the plant changes, the controller keeps the nominal model, the seed fixes the plant
    pe = walker_from_scenario(sc, steps=2, realloop={"rate": 2e-3, "plant_error": 0.05, "seed": 5})
    assert not np.array_equal(pe.walker.plant.p, sc.robot().p)
    assert np.array_equal(pe.walker.controller.model.p, sc.robot().p)
    pe2 = walker_from_scenario(sc, steps=2, realloop={"rate": 2e-3, "plant_error": 0.05, "seed": 5})
    assert np.array_equal(pe.walker.plant.p, pe2.walker.plant.p)
    # the sampled passive gait at 2 ms: the same steps as the continuous walk to the integrator's accuracy
    # (zero torque is held exactly: only the restarts of the integrator at the samples differ; rtol 1e-9)
    cont = walker_from_scenario(sc, steps=2).run()
    assert a.status == cont.status == "completed"
    for s, c in zip(a.steps, cont.steps):
        assert abs(s.duration - c.duration) < 1e-7 and abs(s.step_length - c.step_length) < 1e-7
    for bad, match in (({"rate": 1000.0}, "realloop.rate"), ({"counts": 0}, "realloop.counts"),
                       ({"velocity": "kalman"}, "realloop.velocity"), ({"sample": 1}, "unknown key realloop.sample"),
                       ({"plant_error": 0.9}, "realloop.plant_error"), ({"delay": 2}, "realloop.delay")):
        with pytest.raises(ConfigError, match=match):
            sc.with_changes(realloop=bad)
    with pytest.raises(ConfigError, match="--rate"):
        walker_from_scenario(sc, realloop={"rate": -1.0})


def test_walk_cli_sampled_summary(tmp_path, capsys):
    import json

    from underwalk.cli.main import main

    assert main(["walk", "compass-gait", "--steps", "2", "--rate", "2e-3", "--max-torque", "5", "--json",
                 "--out", str(tmp_path)]) == 0
    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    r = d["realloop"]
    assert r["rate"] == 2e-3 and r["actuator"]["max_torque"] == [5.0] and r["saturated_samples"] == 0
    # one sample per started 2 ms interval of each step
    assert r["samples"] == sum(math.ceil(s["duration"] / 2e-3 - 1e-9) for s in d["steps"])
    assert (tmp_path / "realloop.png").stat().st_size > 0
    assert main(["walk", "compass-gait", "--rate", "1000"]) != 0
    assert "--rate" in capsys.readouterr().err


# --- the Monte Carlo study

def test_robustness_is_reproducible_and_resumes_without_loss_or_duplicates(tmp_path):
    import json

    from underwalk.errors import ConfigError
    from underwalk.studies.robustness import robustness

    sc = load_scenario("compass-gait")
    kw = dict(samples=5, steps=2, seed=3, realloop={"rate": 5e-3, "plant_error": 0.2}, figures=False)
    full = robustness(sc, out=tmp_path / "a", **kw)
    assert full.computed == 5 and full.reused == 0 and len(full.records) == 5
    assert [r["index"] for r in full.records] == list(range(5))
    assert len({tuple(r["plant"]) for r in full.records}) == 5          # five different plants

    # interrupted after two samples: their files are complete, nothing else is written
    class Stop(Exception):
        pass

    def stop_after_two(done, total, rec, reused):
        if done == 2:
            raise Stop

    from underwalk.studies.db import StudyDB

    with pytest.raises(Stop):
        robustness(sc, out=tmp_path / "b", progress=stop_after_two, **kw)
    with StudyDB(tmp_path / "b" / "study.sqlite", create=False) as db:
        assert sorted(r["inputs"]["sample"] for r in db.rows()) == [0, 1]
        # a sample whose record is not this study's is recomputed, not trusted
        row = next(r for r in db.rows() if r["inputs"]["sample"] == 1)
        row["summary"] = {"index": 1, "key": "another study"}
        db.put([row])
    resumed = robustness(sc, out=tmp_path / "b", **kw)
    assert resumed.reused == 1 and resumed.computed == 4
    assert resumed.records == full.records                   # the same samples, each once, bit for bit
    with StudyDB(tmp_path / "b" / "study.sqlite", create=False) as db:
        assert sorted(r["inputs"]["sample"] for r in db.rows()) == list(range(5))
    assert not list((tmp_path / "b").rglob("*.tmp"))
    again = robustness(sc, out=tmp_path / "b", **kw)
    assert again.computed == 0 and again.reused == 5 and again.summary["fraction_walked"] == full.summary["fraction_walked"]
    # another seed: other plants; the same folder refuses another study
    other = robustness(sc, out=tmp_path / "c", **{**kw, "seed": 4})
    assert [r["plant"] for r in other.records] != [r["plant"] for r in full.records]
    with pytest.raises(ConfigError, match="another study"):
        robustness(sc, out=tmp_path / "a", **{**kw, "seed": 4})
    # each worst case is a scenario file that reproduces its sample
    assert full.summary["worst"]
    for w in full.summary["worst"]:
        rec = full.records[w["index"]]
        res = walker_from_scenario(load_scenario(w["file"])).run()
        assert res.status == rec["status"] and res.steps_completed == rec["steps_completed"]
        assert float(res.t[-1]) == rec["t_end"]
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert s["samples"] == 5 and 0.0 <= s["fraction_walked"] <= 1.0


def test_robustness_cli(tmp_path, capsys):
    from underwalk.cli.main import main

    args = ["robustness", "compass-gait", "--samples", "2", "--steps", "1", "--out", str(tmp_path), "--rate", "5e-3",
            "--quiet", "--json"]
    assert main(args) == 0
    import json

    d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert d["samples"] == 2 and d["computed"] == 2 and (tmp_path / "robustness.png").exists()
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["reused"] == 2
    assert main(["robustness", "compass-gait", "--samples", "0", "--steps", "1", "--out", str(tmp_path)]) != 0
    assert "--samples" in capsys.readouterr().err


def test_margins_bracket_the_boundary(tmp_path):
    from underwalk.studies.margins import margins

    sc = load_scenario("compass-gait")
    res = margins(sc, steps=5, seed=0, settings=("plant_error",), realloop={"rate": 5e-3}, iterations=5)
    m = res["margins"]["plant_error"]
    lo, hi = m["walks"], m["fails"]
    assert hi is not None and 0.0 <= lo < hi <= 0.5
    assert hi - lo <= 0.5 / 2 ** 5 * (1 + 1e-12)        # five halvings of [0, 0.5]
    # the bracket is what it says: re-walked from the scenario with the same seed (the same perturbation direction)
    for v, walks in ((lo, True), (hi, False)):
        r = walker_from_scenario(sc, steps=5, realloop={"rate": 5e-3, "seed": 0, "plant_error": v}).run()
        assert (r.status == "completed") == walks
    assert len(m["trials"]) == 2 + 5


def test_margins_cli(tmp_path, capsys):
    from underwalk.cli.main import main

    assert main(["robustness", "compass-gait", "--margins", "counts", "--steps", "1", "--rate", "5e-3", "--out",
                 str(tmp_path), "--quiet", "--iterations", "2"]) == 0
    out = capsys.readouterr().out
    assert "| counts |" in out and (tmp_path / "margins.json").exists() and (tmp_path / "margins.md").exists()
    assert main(["robustness", "compass-gait", "--steps", "1", "--out", str(tmp_path)]) != 0
    assert "--samples" in capsys.readouterr().err


def test_plant_from_a_second_parts_file(tmp_path):
    from underwalk.errors import ConfigError
    from underwalk.robots.parts import ctu_parts_path

    text = ctu_parts_path().read_text()
    assert text.count("mass = 0.0645") == 2            # the half knee actuators of shank and thigh
    (tmp_path / "same.toml").write_text(text)
    (tmp_path / "heavy.toml").write_text(text.replace("mass = 0.0645", "mass = 0.1145"))
    sc = load_scenario("thesis-lagrange4")
    nominal = sc.robot()
    # relative to the scenario file's folder
    scp = tmp_path / "sc.toml"
    scp.write_text(sc.with_changes(realloop={"rate": 1e-3, "plant_parts": "heavy.toml"}).to_toml())
    su = walker_from_scenario(load_scenario(scp), steps=1)
    plant = su.walker.plant
    assert np.array_equal(su.walker.controller.model.p, nominal.p)     # the controller keeps the nominal model
    m_nom = np.array([lk.mass for lk in nominal.params.links])
    m_pl = np.array([lk.mass for lk in plant.params.links])
    # each of the four links carries one half knee actuator: +0.05 kg each, nothing else of the masses changes
    assert np.allclose(m_pl - m_nom, 0.05, rtol=0, atol=1e-12)
    # the shipped parts file as the plant: the nominal plant's parameters, the same walk bit for bit
    same = walker_from_scenario(sc, steps=1, realloop={"rate": 1e-3, "plant_parts": str(tmp_path / "same.toml")})
    assert np.array_equal(same.walker.plant.p, nominal.p)
    a = same.run()
    b = walker_from_scenario(sc, steps=1, realloop={"rate": 1e-3}).run()
    assert np.array_equal(a.q, b.q) and a.status == b.status
    (tmp_path / "bad.toml").write_text("[robot]\n")
    with pytest.raises(ConfigError, match="bad.toml"):
        walker_from_scenario(sc, steps=1, realloop={"plant_parts": str(tmp_path / "bad.toml")})


def test_embedding_tolerance_rows():
    from underwalk.hybrid.status import STATUSES
    from underwalk.studies.embedding import embedding_tolerance

    rows = embedding_tolerance((0.0, 0.02), seeds=2)
    # the nominal plant: the embedding's step strikes in both loops (the sampled one at 1 ms)
    assert rows[0]["continuous"] == rows[0]["sampled"] == 1.0
    assert [r["tol"] for r in rows] == [0.0, 0.02]
    for r in rows:
        assert len(r["statuses"]) == 2 and all(s in STATUSES for pair in r["statuses"] for s in pair)
        assert r["continuous"] == sum(c == "foot_strike" for c, _ in r["statuses"]) / 2


def test_realloop_table_fuzz():
    # any [realloop] table either builds a sampled walker or fails with one ConfigError naming the file
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from underwalk.errors import ConfigError
    from underwalk.hybrid.sampled import REALLOOP_KEYS

    sc = load_scenario("compass-gait")
    leaf = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-2, 2), st.integers(-3, 10 ** 30),
                     st.booleans(), st.text(max_size=6), st.sampled_from(["backward", "butterworth", "lowpass"]))
    value = st.one_of(leaf, st.lists(leaf, max_size=4))
    tables = st.dictionaries(st.sampled_from(sorted(REALLOOP_KEYS) + ["bogus"]), value, max_size=5)

    @settings(max_examples=60, deadline=None, database=None, derandomize=True)
    @given(tables)
    def check(table):
        data = {**sc.data, "realloop": table}
        try:
            from underwalk.scenario import Scenario, check_scenario_data

            check_scenario_data(data, sc.source)
            walker_from_scenario(Scenario(data, sc.source), steps=1)
        except ConfigError as exc:
            msg = str(exc)
            assert sc.source in msg and "\n" not in msg.strip(), msg

    check()
