"""How the compiled phase sits in the code cache: its two integrators, compiled in different processes and
loaded into one, and the guards module that the controllers of one model share.

numba names a compiled function's symbols by its qualified name, its argument types and a counter of
the process that compiled it. The phase module makes each of its integrator-specific functions twice
(DP5 and DOP853, closures of one maker with the same arguments), so two processes that each compiled
one of them could write the same symbol names into the cache. A later process that loaded both then
bound one's symbols to the other's code; the thesis run followed by a DOP853 study in a new process
failed with ``SystemError ... NRT_adapt_ndarray_to_python: 'descr' is NULL``, before every closure
got a qualified name of its own (``_integrator_template._per_method``).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numba
import pytest

CHILD = """
import sys
from underwalk.scenario import load_scenario
from underwalk.walking import walk_scenario
out = []
for method in sys.argv[1:]:
    w = walk_scenario(load_scenario("compass-gait").with_changes(run={"method": method}), steps=2)
    out.append(repr((method, w.status, [(s.duration, s.post_impact_dq.tolist()) for s in w.steps])))
print("|".join(out))
"""


def _run(env, *methods) -> list[str]:
    res = subprocess.run([sys.executable, "-c", CHILD, *methods], env=env, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout.strip().split("|")


def test_integrators_compiled_in_two_processes_load_into_a_third(tmp_path):
    env = dict(os.environ, UNDERWALK_CACHE_DIR=str(tmp_path), MPLBACKEND="Agg")
    (dp5,) = _run(env, "DP5")                          # compiles DP5's phase
    dp5_again, dop853 = _run(env, "DP5", "DOP853")     # loads DP5's from the cache, compiles DOP853's
    both = _run(env, "DP5", "DOP853")                  # loads both from the cache
    assert dp5_again == dp5
    assert "'DOP853', 'completed'" in dop853 and dop853 != dp5   # the other integrator: other round-off
    # the same numbers, to the last bit, as the processes that compiled them
    assert both == [dp5, dop853]


def test_phase_module_functions_have_distinct_names():
    """Every compiled function of a phase module has a qualified name of its own (the symbols' root)."""
    from underwalk.control import Passive
    from underwalk.hybrid.compiled import phase_module
    from underwalk.robots import compass_gait

    model = compass_gait()
    mod = phase_module(model, Passive(model))
    names = [v.py_func.__qualname__ for v in vars(mod).values() if isinstance(v, numba.core.dispatcher.Dispatcher)]
    assert "simulate_dp5" in names and "simulate_dop853" in names
    dup = sorted({n for n in names if names.count(n) > 1})
    assert not dup, f"compiled functions sharing a qualified name: {dup}"


def test_controllers_of_one_model_share_its_guards_module():
    """The guards, the event location and the plant's own solve depend on the model alone: one module per model
    structure, imported by the phase module of each controller (built here, compiled lazily, not run)."""
    from underwalk.control import Passive
    from underwalk.control.actuators import HeldTorque
    from underwalk.hybrid.compiled import guards_module, phase_module
    from underwalk.robots import compass_gait

    model = compass_gait()
    a = phase_module(model, Passive(model))
    b = phase_module(model, HeldTorque(model))
    g = guards_module(model)
    assert a is not b
    for name in g.__all__:
        assert getattr(a, name) is getattr(g, name) and getattr(b, name) is getattr(g, name), name
    assert a.guard_values.py_func.__module__ == g.__name__


def test_single_runs_and_the_batch_share_one_specialization():
    """numba types a read-only array apart from a writable one: the arrays a single run passes (plant parameters,
    controller data) have the types of the writable copies the batch passes each run, so the batch calls the
    simulate that single runs compiled instead of compiling a second one. Writable controller data stays shared
    (the sampled loop writes its held torque into it)."""
    from numba import typeof

    from underwalk.control.actuators import HeldTorque
    from underwalk.hybrid import PhaseSimulator
    from underwalk.robots import compass_gait
    from underwalk.scenario import load_scenario
    from underwalk.studies.batch import prepare_points

    ph = prepare_points(load_scenario("thesis-lagrange4"), [{"dq1": 1.0}])[0].sim.phase
    assert not ph.plant.p.flags.writeable          # the model's own array: immutable
    assert typeof(ph.pp) == typeof(ph.pp.copy())
    assert typeof(ph.cd) == typeof(tuple(a.copy() for a in ph.cd))
    assert typeof(ph.c) == typeof(ph.c.copy()) and ph.c is not ph.controller.phase
    model = compass_gait()
    held = HeldTorque(model)
    hp = PhaseSimulator(model, held, [])
    assert hp.cd[0] is held.hold


class _Terminal:
    def __init__(self, tty: bool):
        self.tty, self.text = tty, ""

    def isatty(self) -> bool:
        return self.tty

    def write(self, s: str) -> int:
        self.text += s
        return len(s)

    def flush(self) -> None:
        pass


def test_first_batch_compile_is_announced_once_on_a_terminal(tmp_path):
    import types

    from underwalk.hybrid import compiled

    mod = types.SimpleNamespace(__name__="underwalk_hyb_test0000", __file__=str(tmp_path / "underwalk_hyb_test0000.py"))
    quiet = _Terminal(False)
    assert not compiled.announce_batch_compile(mod, "DP5", quiet) and quiet.text == ""   # not a terminal
    tty = _Terminal(True)
    assert compiled.announce_batch_compile(mod, "DP5", tty)
    assert "compiling the batch simulator (DP5" in tty.text
    assert not compiled.announce_batch_compile(mod, "DP5", tty)                          # once per process
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "__pycache__" / "underwalk_hyb_test0000.simulate_batch_dop853-12.py311.nbi").write_bytes(b"")
    assert not compiled.announce_batch_compile(mod, "DOP853", _Terminal(True))          # cached already


def test_batch_and_single_runs_leave_one_simulate_in_the_cache():
    """After a single thesis run and a batch of the same phase, numba's cache index of the phase's simulate holds
    the single run's signature and no literal-typed one (a literal ``False`` from the batch compiled a second
    simulate, 5-15 s, when ``with_outputs`` was written as a constant there)."""
    from numba import typeof

    from underwalk.scenario import load_scenario
    from underwalk.studies.batch import prepare_points, run_prepared

    sc = load_scenario("thesis-lagrange4")
    pr = prepare_points(sc, [{"dq1": 1.0}, {"dq1": 1.5}])
    ph = pr[0].sim.phase
    ph.run(pr[0].x0[:4], pr[0].x0[4:], 0.25)
    run_prepared(pr)
    try:
        from numba.core.caching import FunctionCache

        index = FunctionCache(ph.mod.simulate_dp5.py_func)._cache_file._load_index()
    except (ImportError, AttributeError) as exc:     # numba's cache internals moved: nothing to read here
        pytest.skip(f"numba's cache index is not readable here ({exc})")
    keys = [k[0] for k in index]
    s = ph.settings
    expected = tuple(typeof(v) for v in (pr[0].x0, 0.0, 0.25, s.rtol, s.atol, 0.0, s.max_step, ph.pp, ph.same,
                                         ph.act, ph.cd, ph.c, ph.ground, ph.gk, ph.gp, ph.lim, s.max_points, 64, True))
    assert expected in keys
    assert not [k for k in keys if "Literal" in repr(k)]


CALLEES = """
import sys
from underwalk.scenario import load_scenario
from underwalk.walking import walk_scenario
walk_scenario(load_scenario("compass-gait"), steps=1)
mod = sys.modules[[n for n in sys.modules if n.startswith("underwalk_hyb_")][0]]
for name in ("_record_event", "guard_active", "_interp", "_locate"):
    print(name, len(getattr(mod, name).signatures), "Literal" in repr(getattr(mod, name).signatures))
"""


def test_simulates_callees_compile_once_each(tmp_path):
    """In a fresh code cache, one phase compiles each of simulate's callees once. A literal argument at a call
    site (a bare 0, -1, True or False) is a type of its own for numba: _record_event and guard_active were
    compiled two and three times (about 0.3 s of a cold build) before their call sites passed typed values.
    (``_interp`` and ``_locate`` get the integrator's code as a literal on purpose: one build each.)"""
    env = dict(os.environ, UNDERWALK_CACHE_DIR=str(tmp_path), MPLBACKEND="Agg")
    res = subprocess.run([sys.executable, "-c", CALLEES], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    got = {line.split()[0]: (int(line.split()[1]), line.split()[2] == "True") for line in res.stdout.splitlines()}
    assert got["_record_event"] == (1, False), got
    assert got["guard_active"] == (1, False), got
    assert got["_interp"][0] == 1 and got["_locate"][0] == 1, got
