"""--set PATH=SPEC, grids, random and Latin-hypercube samples, apply on scenario data, progress bars.

No simulation runs here: apply is judged by the scenario loader's checker and by
the models it builds (parameter vectors and mass matrices compared bit for bit).
"""

from __future__ import annotations

import io
import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import underwalk.scenario as scenario_module
from underwalk import progress as P
from underwalk.errors import ConfigError, ParameterError, UnderwalkError
from underwalk.model.chain import THESIS_FOUR_LINK
from underwalk.model.params import ChainParams, Link
from underwalk.robots import four_link_ctu, rabbit
from underwalk.robots.four_link import Walker
from underwalk.robots.links import data_path, parse_links
from underwalk.scenario import Scenario, load_scenario, scenario_names
from underwalk.studies import sampling as S


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def same_bits(a, b) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and np.array_equal(bits(a), bits(b))


@pytest.fixture(autouse=True)
def _fresh_caches():
    """The materialization caches remember the loader's behaviour: start every test without them."""
    S._ROBOTS.clear()
    S._PRESETS.clear()
    yield
    S._ROBOTS.clear()
    S._PRESETS.clear()


# ---------------------------------------------------------------------------------------------- parsing

def test_parse_kinds_and_aliases():
    s = S.parse_set("control.omega=20:80:5")
    assert (s.name, s.path, s.kind) == ("control.omega", "control.omega", "grid")
    assert s.values == tuple(range(20, 81, 5)) and len(s.values) == 13
    assert all(isinstance(v, int) for v in s.values)
    s = S.parse_set("dq1=0.5..2")
    assert (s.name, s.path, s.kind, s.lo, s.hi) == ("dq1", "initial.dq[0]", "range", 0.5, 2.0)
    assert S.parse_set("gain=100,1000").values == (100, 1000)
    assert S.parse_set("gain=100,1000").path == "control.gain"
    assert S.parse_set("t_max=0.3").path == "run.t_max"
    assert S.parse_set("stop.scuff=stop,continue").values == ("stop", "continue")
    assert S.parse_set("initial.project=true,false").values == (True, False)
    assert S.parse_set(" robot.links[0].mass = 0.3 ").values == (0.3,)
    assert S.parse_path("constraints.q2.points[1][1]") == ("constraints", "q2", "points", 1, 1)


def test_grid_includes_hi_despite_round_off():
    v = S.parse_set("robot.links[0].mass=0.25:0.30:0.01").values
    assert len(v) == 6
    assert v == tuple(0.25 + i * 0.01 for i in range(6))        # lo + i step, not repeated addition
    assert abs(v[-1] - 0.30) < 1e-15                             # hi, to round-off
    assert len(S.parse_set("x.y=0:1:0.1").values) == 11         # 1 / 0.1 is 10 only to round-off
    assert S.parse_set("x.y=0:1:0.3").values == (0.0, 0.3, 0.6, 0.8999999999999999)   # hi is no grid point: below
    assert S.parse_set("x.y=2:2:1").values == (2,)
    assert S.parse_set("x.y=-1:1:0.5").values == (-1.0, -0.5, 0.0, 0.5, 1.0)


@settings(max_examples=200, deadline=None)
@given(a=st.integers(-10_000, 10_000), s=st.integers(1, 1000), k=st.integers(0, 200), d=st.integers(0, 6))
def test_grid_counts_decimal_inputs(a, s, k, d):
    """lo:hi:step written in decimals with hi = lo + k step has k + 1 values, the last within round-off of hi."""
    scale = 10.0 ** d
    lo, step, hi = a / scale, s / scale, (a + k * s) / scale
    v = S.parse_set(f"x.y={lo!r}:{hi!r}:{step!r}").values
    assert len(v) == k + 1
    assert all(v[i] == lo + i * step for i in range(len(v)))
    # the error of lo + k step against the decimal hi: a few ulps of the largest magnitude involved
    assert abs(v[-1] - hi) <= 8 * np.finfo(float).eps * max(abs(lo), abs(hi), k * step, 1e-300)


@pytest.mark.parametrize("text, words", [
    ("control.gain", ["--set control.gain", "PATH=SPEC"]),
    ("control.gain=", ["nothing after '='"]),
    ("control.gain=1:2", ["lo:hi:step", "'1:2'"]),
    ("control.gain=2:1:0.5", ["hi = 1", "below lo = 2"]),
    ("control.gain=1:2:0", ["step = 0", "> 0"]),
    ("control.gain=1:2:-1", ["step = -1"]),
    ("control.gain=1..1", ["'1..1'", "lo < hi"]),
    ("control.gain=1..2..3", ["lo..hi"]),
    ("control.gain=a..2", ["lo = 'a'", "number"]),
    ("control.gain=nan", ["'nan'", "finite"]),
    ("control.gain=-inf", ["'-inf'", "finite"]),
    ("control.gain=1e999", ["1e999", "too large"]),
    ("control.gain=1,,2", ["empty value"]),
    ("control=1", ["whole table"]),
    ("initial[0]=1", ["whole table"]),
    ("control..gain=1", ["not a key"]),
    ("control.gain[-1]=1", ["not a key"]),
    ("__import__('os').x=1", ["not a key"]),
])
def test_parse_errors_name_flag_and_value(text, words):
    with pytest.raises(ConfigError) as exc:
        S.parse_set(text, flag="--set")
    msg = str(exc.value)
    assert msg.startswith("--set ") and "\n" not in msg
    for w in words:
        assert w in msg, msg


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=60) | st.from_regex(r"[a-z_.\[\]0-9]{1,20}=[-+0-9.,:e]{0,20}", fullmatch=True))
def test_parse_any_text_one_clear_error(text):
    """Any text gives a SetSpec or one UnderwalkError (never another exception), in one line naming the flag."""
    try:
        s = S.parse_set(text)
    except UnderwalkError as exc:
        msg = str(exc)
        assert "\n" not in msg and (msg.startswith("--set") or "sweep_runs" in msg)
    else:
        assert s.kind in ("value", "list", "grid", "range") and s.path


def test_parse_bounds(monkeypatch):
    with pytest.raises(ParameterError, match="sweep_runs.*UNDERWALK_MAX_SWEEP_RUNS"):
        S.parse_set("control.gain=0:1:1e-300")
    monkeypatch.setenv("UNDERWALK_MAX_SWEEP_RUNS", "10000")
    with pytest.raises(ParameterError, match="sweep_runs"):
        S.parse_set("control.gain=" + ",".join(["1"] * 10_001))
    with pytest.raises(ConfigError, match="more than"):
        S.parse_set("x.y=" + "1" * 200_000)


# ---------------------------------------------------------------------------------------------- points

def test_grid_product_order_and_bound(monkeypatch):
    a, b = S.parse_set("dq1=0.5:2:0.5"), S.parse_set("gain=100,1000")
    pts = S.points([a, b])
    assert len(pts) == 4 * 2
    assert pts[:3] == [{"dq1": 0.5, "gain": 100}, {"dq1": 0.5, "gain": 1000}, {"dq1": 1.0, "gain": 100}]
    assert len({tuple(p.items()) for p in pts}) == 8
    monkeypatch.setenv("UNDERWALK_MAX_SWEEP_RUNS", "7")
    with pytest.raises(ParameterError, match="4 x 2 = 8 runs"):
        S.points([a, b])


def test_point_errors():
    r, g, v = S.parse_set("dq1=0.5..2"), S.parse_set("gain=1:3:1"), S.parse_set("run.t_max=0.3")
    with pytest.raises(ConfigError, match=r"--set dq1=0.5..2: lo..hi is a range for --sample random"):
        S.points([r])
    with pytest.raises(ConfigError, match=r"--set gain=1:3:1: --sample lhs draws from ranges"):
        S.points([r, g], "lhs", n=4)
    with pytest.raises(ConfigError, match="no range to sample"):
        S.points([v], "random", n=4)
    with pytest.raises(ConfigError, match="--samples 0"):
        S.points([r], "random", n=0)
    with pytest.raises(ConfigError, match="--seed -1"):
        S.points([r], "random", n=3, seed=-1)
    with pytest.raises(ConfigError, match="--sample 'sobol': choose one of grid, random, lhs"):
        S.points([r], "sobol", n=3)
    with pytest.raises(ConfigError, match=r"--set initial.dq\[0\]=1: initial.dq\[0\] is already set by --set dq1"):
        S.points([S.parse_set("dq1=1,2"), S.parse_set("initial.dq[0]=1")])


@pytest.mark.parametrize("sample", ["random", "lhs"])
def test_samples_reproducible_and_in_the_box(sample):
    specs = [S.parse_set("dq1=0.5..2"), S.parse_set("control.omega=20..80"), S.parse_set("run.t_max=0.3")]
    a = S.points(specs, sample, n=50, seed=7)
    assert a == S.points(specs, sample, n=50, seed=7)
    assert a != S.points(specs, sample, n=50, seed=8)
    assert len(a) == 50
    for p in a:
        assert 0.5 <= p["dq1"] <= 2.0 and 20.0 <= p["control.omega"] <= 80.0 and p["run.t_max"] == 0.3
        assert type(p["dq1"]) is float
    assert len({p["dq1"] for p in a}) == 50


@pytest.mark.parametrize("n, seed", [(1, 0), (7, 1), (64, 2), (500, 3)])
def test_lhs_stratified(n, seed):
    """Each of the n equal strata of every range holds exactly one of the n points."""
    specs = [S.parse_set("x.a=0..8"), S.parse_set("x.b=0.5..2"), S.parse_set("x.c=-3..-1")]
    pts = S.points(specs, "lhs", n=n, seed=seed)
    for s in specs:
        u = np.array([(p[s.name] - s.lo) / (s.hi - s.lo) for p in pts])
        strata = np.floor(u * n).astype(int)
        assert sorted(strata.tolist()) == list(range(n)), s.name


def test_random_is_not_stratified():
    """The contrast that makes the stratification test meaningful: a uniform sample leaves strata empty."""
    pts = S.points([S.parse_set("x.a=0..8")], "random", n=64, seed=2)
    strata = {int(p["x.a"] / 8 * 64) for p in pts}
    assert len(strata) < 64


def test_inputs_meta():
    specs = [S.parse_set("gain=100,1000"), S.parse_set("dq1=0.5..2")]
    grid = S.inputs_meta(specs[:1])
    assert grid == [{"name": "gain", "path": "control.gain", "kind": "grid", "spec": "100,1000", "values": [100, 1000]}]
    lhs = S.inputs_meta(specs[1:], "lhs", seed=3)
    assert lhs[0]["kind"] == "lhs" and (lhs[0]["lo"], lhs[0]["hi"], lhs[0]["seed"]) == (0.5, 2.0, 3)


# ---------------------------------------------------------------------------------------------- apply

@pytest.fixture(scope="module")
def lagrange4():
    return load_scenario("thesis-lagrange4")


def test_apply_returns_a_new_checked_dict(lagrange4):
    before = repr(lagrange4.data)
    d = S.apply(lagrange4.data, {"dq1": 1.2, "gain": 1000, "stop.strike_distance": 0.04}, lagrange4.source)
    assert repr(lagrange4.data) == before
    assert d["initial"]["dq"][0] == 1.2 and d["initial"]["dq"][1:] == lagrange4.data["initial"]["dq"][1:]
    assert d["control"] == {"gain": 1000.0} and type(d["control"]["gain"]) is float   # the file's type
    assert d["stop"]["strike_distance"] == 0.04
    assert d["initial"] is not lagrange4.data["initial"]
    scenario_module.check_scenario_data(d, "again")


@pytest.mark.parametrize("values, message", [
    ({"control.gain": -5}, "--set control.gain=-5: control.gain = -5.0: must be >= 0"),
    ({"gain": -5}, "--set gain=-5: control.gain = -5.0: must be >= 0"),
    ({"initial.dq[7]": 1.0}, "--set initial.dq[7]=1.0: initial.dq[7]: index out of range (initial.dq has 4 entries: 0..3)"),
    ({"control.foo": 1}, "--set control.foo=1: unknown key control.foo (allowed:"),
    ({"foo.bar": 1}, "--set foo.bar=1: unknown table [foo]"),
    ({"stop.scuff": 3}, "--set stop.scuff=3: stop.scuff = 3: must be text (the scenario has 'stop')"),
    ({"stop.scuff": "sometimes"}, "--set stop.scuff=sometimes: stop.scuff = 'sometimes': choose one of"),
    ({"stop.foot_strike": 1}, "--set stop.foot_strike=1: stop.foot_strike is true in the scenario: give true or false"),
    ({"run.t_max": "long"}, "--set run.t_max=long: run.t_max = 'long': must be a number (the scenario has 0.25)"),
    ({"initial.q": 1.0}, "--set initial.q=1.0: initial.q is a list of 4: set one entry, e.g. initial.q[0]"),
    ({"initial.q[0][1]": 1.0}, "--set initial.q[0][1]=1.0: initial.q[0] is not a list"),
    ({"control.k1[0]": 1.0}, "--set control.k1[0]=1.0: control.k1 is not in the scenario: there is no list to index"),
    ({"control.omega": 20, "control.gain": 3}, "--set control.omega=20 --set control.gain=3: control.omega conflicts with"
                                               " control.gain"),
    ({"control.zeta": 0.7}, "--set control.zeta=0.7: control.zeta = 0.7 is given without control.omega"),
    ({"run.max_step": 1e-9}, "--set run.max_step=1e-09: run.t_max = 0.25 s with run.max_step = 1e-09 s needs"),
    ({"dq1": 1.0, "initial.dq[0]": 2.0}, "--set initial.dq[0]: initial.dq[0] is already set by --set dq1"),
    ({"constraints.q2.points[1]": 3.3}, "--set constraints.q2.points[1]=3.3: constraints.q2.points[1] is a list of 2"),
    ({"constraints.q2.points[9][1]": 3.3}, "--set constraints.q2.points[9][1]=3.3: constraints.q2.points[9]: index out"),
])
def test_apply_errors_name_flag_path_and_value(lagrange4, values, message):
    with pytest.raises(UnderwalkError) as exc:
        S.apply(lagrange4.data, values, lagrange4.source)
    assert str(exc.value).startswith(message), str(exc.value)


def test_control_ways_replace_each_other(lagrange4):
    d = S.apply(lagrange4.data, {"control.omega": 20}, lagrange4.source)
    assert d["control"] == {"omega": 20}
    assert S.notes(lagrange4.data, ["control.omega"]) == [
        "control.omega replaces control.gain = 100.0 (one way of giving the feedback at a time)"]
    d = S.apply(lagrange4.data, {"control.omega": 20.0, "control.zeta": 0.7}, lagrange4.source)
    assert d["control"] == {"omega": 20.0, "zeta": 0.7}
    walker = load_scenario("three-link-walker")
    d = S.apply(walker.data, {"control.gain": 50.0}, walker.source)
    assert d["control"] == {"gain": 50.0}                      # finite_time dropped
    with pytest.raises(ConfigError, match=r"control.finite_time is not in the scenario"):
        S.apply(d, {"control.finite_time[0]": 0.8}, walker.source)
    d = S.apply(walker.data, {"control.finite_time[0]": 0.8}, walker.source)
    assert d["control"] == {"finite_time": [0.8, 0.1]}
    alpha = r"^--set control.finite_time\[0\]=1.0: control.finite_time\[0\] \(alpha\) = .*1.0\)?: must be < 1"
    with pytest.raises(ConfigError, match=alpha):
        S.apply(walker.data, {"control.finite_time[0]": 1.0}, walker.source)


def test_apply_on_every_shipped_scenario():
    """A value of each kind of scenario: three-constraint presets, tables, the embedding, the passive walker."""
    cases = {
        "thesis-acrobot": ({"constraints.q2.points[0][1]": 3.4, "stop.phase_end": 0.25},
                           lambda d: d["constraints"]["q2"]["points"][0][1] == 3.4
                           and d["constraints"]["q3"]["kind"] == "constant"),
        "thesis-embedding": ({"embedding.knee_omega": 30.0, "initial.q[0]": -0.12, "stop.strike_distance": 0.04},
                             lambda d: d["embedding"]["knee_omega"] == 30.0 and d["initial"]["q"][0] == -0.12),
        "thesis-lagrange": ({"dq1": 1.1, "initial.project": True}, lambda d: d["initial"]["project"] is True),
        "thesis-lagrange4": ({"constraints.q3.points[2][1]": -0.1}, lambda d: d["constraints"]["q3"]["points"][2][1] == -0.1),
        "thesis-regression": ({"constraints.q2.coefs[0]": 3.6}, lambda d: d["constraints"]["q2"]["coefs"][0] == 3.6),
        "three-link-walker": ({"control.omega": 20.0, "walk.steps": 5, "constraints.q3.coefs[1]": -0.9},
                              lambda d: d["control"] == {"omega": 20.0} and d["walk"]["steps"] == 5),
        "compass-gait": ({"ground.slope": 0.04, "initial.dq[1]": -2.3, "walk.steps": 3.0},
                         lambda d: d["ground"]["slope"] == 0.04 and d["walk"]["steps"] == 3 and type(d["walk"]["steps"]) is int),
    }
    assert set(cases) == set(scenario_names()), "a new shipped scenario: add a case"
    for name, (values, ok) in cases.items():
        sc = load_scenario(name)
        d = S.apply(sc.data, values, sc.source)
        assert ok(d), name
        Scenario(d, sc.source)                  # a valid Scenario (the checker passed inside apply)
    emb = load_scenario("thesis-embedding")
    with pytest.raises(ConfigError, match=r"--set gain=100: \[control\] does not apply to method = 'embedding'"):
        S.apply(emb.data, {"gain": 100}, emb.source)
    with pytest.raises(ConfigError, match=r"--set dq1=1.0: initial.dq is not in the scenario: the embedding starts"):
        S.apply(emb.data, {"dq1": 1.0}, emb.source)
    with pytest.raises(ConfigError, match=r"--set robot.links\[0\].mass: the robot of method = 'embedding' is fixed"):
        S.apply(emb.data, {"robot.links[0].mass": 0.3}, emb.source)
    cg = load_scenario("compass-gait")
    with pytest.raises(ConfigError, match=r"--set control.gain=100: \[control\] does not apply to method = 'passive'"):
        S.apply(cg.data, {"control.gain": 100}, cg.source)


def test_preset_written_out_evaluates_the_same(lagrange4):
    """The preset's tables rebuild the same constraint functions, bit for bit (values and two derivatives)."""
    d = S.expand_preset(lagrange4.data, lagrange4.source)
    assert "preset" not in d["constraints"] and set(d["constraints"]) == {"name", "q2", "q3", "q4"}
    a, b = lagrange4.constraints(), Scenario(d, lagrange4.source).constraints()
    x = np.linspace(-0.3, 0.5, 97)
    for i in a.indices:
        for f in ("__call__", "d1", "d2"):
            assert same_bits(getattr(a[i], f)(x), getattr(b[i], f)(x)), (i, f)
    assert S.notes(lagrange4.data, ["constraints.q2.points[1][1]"]) == [
        "constraints.preset = 'lagrange4' written out as its [constraints.qN] tables (same floats)"]
    d = S.apply(lagrange4.data, {"constraints.q2.points[1][1]": 3.3}, lagrange4.source)
    c = Scenario(d, lagrange4.source).constraints()
    # the knot moved (through it to the round-off of the interpolating polynomial's coefficients), the others did not
    assert abs(float(c[1](0.0)) - 3.3) < 1e-12 and abs(float(a[1](0.0)) - 3.3) > 0.1
    assert same_bits(c[2](x), a[2](x)) and same_bits(c[3](x), a[3](x))


# ---------------------------------------------------------------------------------------------- robots

def _hand_built(params: ChainParams, i: int, attr: str, value: float) -> ChainParams:
    links = list(params.links)
    k = links[i]
    vals = {"length": k.length, "mass": k.mass, "com": k.com, "inertia": k.inertia}
    vals[attr] = value
    links[i] = Link(vals["length"], vals["mass"], vals["com"], vals["inertia"], k.name)
    return ChainParams(tuple(links), params.gravity, params.actuated, params.parents, params.swing)


@pytest.mark.parametrize("name", ["three-link-walker", "compass-gait"])
def test_robot_paths_change_p_at_the_right_entry(name):
    sc = load_scenario(name)
    model = sc.robot()
    n = model.n
    p0 = model.p.copy()
    d0 = S.materialize_robot(sc.data, sc.source)
    assert "robot" not in d0["scenario"] and "robot" in d0
    same = Scenario(d0, sc.source).robot()
    assert same_bits(same.p, p0) and same.coords.order == model.coords.order
    q = np.linspace(-0.3, 0.4, n) + np.array([0.0] + [np.pi] + [0.1] * (n - 2))[:n]
    assert same_bits(same.mass_matrix(q), model.mass_matrix(q))
    row = {"length": 0, "mass": 1, "com": 2, "inertia": 3}
    for i in range(n):
        for attr, k in row.items():
            lk = model.params.links[i]
            value = {"length": lk.length * 1.1, "mass": lk.mass * 1.25, "com": lk.com * 0.9,
                     "inertia": lk.inertia + 0.01}[attr]
            d = S.apply(sc.data, {f"robot.links[{i}].{attr}": value}, sc.source)
            p = Scenario(d, sc.source).robot().p
            expected = p0.copy()
            expected[k * n + i] = value
            assert same_bits(p, expected), (i, attr)
            assert same_bits(p, _hand_built(model.params, i, attr, value).vector()), (i, attr)
    d = S.apply(sc.data, {"robot.gravity": 9.0}, sc.source)
    assert Scenario(d, sc.source).robot().p[-1] == 9.0


def test_index_lists_set_each_entry():
    """robot.links[0,1].mass puts one value into both legs: the walker stays symmetric."""
    w = load_scenario("three-link-walker")
    spec = S.parse_set("robot.links[0,1].mass=10:14:2")
    assert spec.path == "robot.links[0,1].mass" and spec.tokens == ("robot", "links", (0, 1), "mass")
    d = S.apply(w.data, {spec.name: 12.0}, w.source)
    m = Scenario(d, w.source).robot()
    expected = w.robot().p.copy()
    expected[3:5] = 12.0                                          # masses of links 1 and 2 (layout l, m, c, I, g)
    assert same_bits(m.p, expected) and m.is_symmetric()
    d = S.apply(w.data, {"initial.dq[1,2]": 0.5}, w.source)
    assert d["initial"]["dq"][1:] == [0.5, 0.5] and d["initial"]["dq"][0] == w.data["initial"]["dq"][0]
    with pytest.raises(ConfigError, match=r"^--set robot.links\[0,1\].mass=-1.0: robot.links\[0\].mass = -1.0 kg"):
        S.apply(w.data, {"robot.links[0,1].mass": -1.0}, w.source)
    with pytest.raises(ConfigError, match=r"robot.links\[5\]: index out of range"):
        S.apply(w.data, {"robot.links[0,5].mass": 1.0}, w.source)
    with pytest.raises(ConfigError, match=r"\[1,1\] names an index twice"):
        S.parse_set("initial.dq[1,1]=0")
    with pytest.raises(ConfigError, match="names 1156 values; at most 1024"):
        S.parse_path("a.b[" + ",".join(map(str, range(34))) + "].c[" + ",".join(map(str, range(34))) + "]")


@settings(max_examples=60, deadline=None)
@given(v=st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**30, 10**30) | st.booleans() | st.text(max_size=5))
def test_apply_judges_like_the_file_checker(v):
    """apply accepts a value exactly when the scenario checker accepts the same value written in the file."""
    sc = load_scenario("thesis-lagrange4")
    data = dict(sc.data, stop=dict(sc.data["stop"], strike_distance=v))
    try:
        scenario_module.check_scenario_data(data, "file")
        file_ok = True
    except UnderwalkError:
        file_ok = False
    try:
        d = S.apply(sc.data, {"stop.strike_distance": v}, sc.source)
        ok = True
    except UnderwalkError as exc:
        ok = False
        assert str(exc).startswith("--set stop.strike_distance=")
    # a number becomes a float as in the file (0.05): True and text are refused by type before the checker sees them
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        assert ok == file_ok
        if ok:
            assert d["stop"]["strike_distance"] == float(v)
    else:
        assert not ok


def test_robot_value_errors():
    sc = load_scenario("three-link-walker")
    with pytest.raises(ConfigError, match=r"^--set robot.links\[0\].mass=-1.0: robot.links\[0\].mass = -1.0 kg: must be > 0"):
        S.apply(sc.data, {"robot.links[0].mass": -1.0}, sc.source)
    with pytest.raises(ConfigError, match=r"^--set robot.links\[0\].com=2.0: robot.links\[0\].com = 2.0 m: must be <= 1"):
        S.apply(sc.data, {"robot.links[0].com": 2.0}, sc.source)
    with pytest.raises(ConfigError, match=r"^--set robot.links\[3\].mass=1.0: robot.links\[3\]: index out of range"
                                          r" \(robot.links has 3 entries: 0..2\)"):
        S.apply(sc.data, {"robot.links[3].mass": 1.0}, sc.source)
    with pytest.raises(ConfigError, match=r"robot.links\[0\].density: unknown key"):
        S.apply(sc.data, {"robot.links[0].density": 1.0}, sc.source)
    bad = dict(sc.data, scenario=dict(sc.data["scenario"], robot="no-such-robot"))
    with pytest.raises(ConfigError, match=r"^--set robot.links\[0\].mass: the scenario's robot cannot be built:.*"
                                          r"unknown robot 'no-such-robot'"):
        S.apply(bad, {"robot.links[0].mass": 1.0}, "<memory>")


def test_rabbit_and_a_robot_file(tmp_path):
    """Literature walkers from data files and a robot given as a file path keep their p and coordinates."""
    ref = rabbit()
    data = {"scenario": {"name": "r", "robot": "rabbit", "method": "passive"},
            "initial": {"q": [0.1, 0.2, 3.0, -0.2, 0.1], "dq": [0.0] * 5}}
    d = S.apply(data, {"robot.links[4].mass": 13.0}, "<memory>")
    assert d["robot"]["links"][4]["name"] == "torso"
    p = Scenario(d, "<memory>").robot().p
    assert same_bits(p, _hand_built(ref.params, 4, "mass", 13.0).vector())
    # the stance tibia's com of the data file is measured from the knee (com_from = "distal"): the table has it
    # from the foot, as the model does
    assert d["robot"]["links"][0]["com"] == ref.params.links[0].com == 0.4 - 0.24
    shutil.copy(data_path("rabbit.toml"), tmp_path / "my_rabbit.toml")
    (tmp_path / "s.toml").write_text('[scenario]\nname = "s"\nrobot = "my_rabbit.toml"\nmethod = "passive"\n'
                                     '[initial]\nq = [0.1, 0.2, 3.0, -0.2, 0.1]\ndq = [0.0, 0.0, 0.0, 0.0, 0.0]\n')
    sc = load_scenario(tmp_path / "s.toml")
    d = S.materialize_robot(sc.data, sc.source)
    assert same_bits(Scenario(d, sc.source).robot().p, ref.p)


def test_link_table_of_four_link_ctu_is_exact():
    """The CTU walker built from its parts file, written out as a link table: the same p and dynamics, bit for bit."""
    ref = four_link_ctu()                                     # thesis coordinates
    table = S.link_table(ref.params, "four-link-ctu")
    params = parse_links(table, "<materialized>", "robot").params
    assert same_bits(params.vector(), ref.p)
    again = Walker(params, THESIS_FOUR_LINK, name="again")
    q, dq = np.array([-0.1213, 3.5612, -0.1812, 0.2188]), np.array([1.5, -7.9128, 4.8934, 4.8934])
    assert same_bits(again.mass_matrix(q), ref.mass_matrix(q))
    tau = np.array([1.0, -2.0, 0.5])
    assert same_bits(again.forward_dynamics(q, dq, tau), ref.forward_dynamics(q, dq, tau))


def _loader_keeps_thesis_coordinates() -> bool:
    ref = four_link_ctu()
    data = {"scenario": {"name": "t", "coordinates": "thesis", "method": "passive"},
            "robot": S.link_table(ref.params, "four-link-ctu"),
            "initial": {"q": [0.0, 3.0, 0.0, 0.0], "dq": [0.0] * 4}}
    try:
        return Scenario(data, "<probe>").robot().coords.order == THESIS_FOUR_LINK.order
    except UnderwalkError:
        return False


def _check_thesis_materialized(sc):
    d = S.apply(sc.data, {"robot.links[0].mass": sc.robot().params.links[0].mass}, sc.source)
    m = Scenario(d, sc.source).robot()
    assert m.coords.order == THESIS_FOUR_LINK.order and d["scenario"]["coordinates"] == "thesis"
    assert same_bits(m.p, sc.robot().p)
    d = S.apply(sc.data, {"robot.links[0].mass": 0.3}, sc.source)
    assert Scenario(d, sc.source).robot().p[4] == 0.3


def test_four_link_ctu_in_thesis_coordinates(lagrange4):
    """Either the loader keeps scenario.coordinates for an inline table (then materializing is exact) or one message."""
    if _loader_keeps_thesis_coordinates():
        _check_thesis_materialized(lagrange4)
    else:
        with pytest.raises(ConfigError) as exc:
            S.apply(lagrange4.data, {"robot.links[0].mass": 0.3}, lagrange4.source)
        msg = str(exc.value)
        assert msg.startswith("--set robot.links[0].mass: four-link-ctu in coordinates 'thesis-ch4'") and \
            "ignores scenario.coordinates = 'thesis'" in msg, msg


def test_thesis_materialization_lights_up_when_the_loader_keeps_coordinates(lagrange4, monkeypatch):
    """With a loader that builds an inline 4-link table in scenario.coordinates (the change docs/studies.md asks
    for), the same apply gives the thesis robot with the same p bit for bit: the check above is not vacuous."""
    plain = Scenario.robot

    def robot(self):
        coords = self.data.get("scenario", {}).get("coordinates")
        if self._robot is None and "robot" in self.data and coords == "thesis":
            self._robot = Walker(parse_links(self.data["robot"], self.source).params, THESIS_FOUR_LINK, name="inline")
        return plain(self)

    monkeypatch.setattr(Scenario, "robot", robot)
    assert _loader_keeps_thesis_coordinates()
    _check_thesis_materialized(lagrange4)


# ---------------------------------------------------------------------------------------------- progress

class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_on_and_off(monkeypatch):
    monkeypatch.setenv(P.ENV, "1")
    out = io.StringIO()
    with P.progress(10, "sweep demo", file=out) as bar:
        assert bar.enabled
        for _ in range(10):
            bar.update(1)
        bar.note("0 failed")
    text = out.getvalue()
    assert "sweep demo" in text and "10/10" in text and "run/s" in text and "<" in text, text   # rate and time left
    monkeypatch.setenv(P.ENV, "0")
    quiet = _Tty()
    with P.progress(10, "sweep demo", file=quiet) as bar:
        bar.update(10)
        bar.note("x")
    assert not bar.enabled and bar.n == 10 and quiet.getvalue() == ""
    monkeypatch.delenv(P.ENV)
    pipe = io.StringIO()                                           # not a terminal
    with P.progress(5, "reproduce", file=pipe) as bar:
        bar.update(5)
    assert pipe.getvalue() == "" and not bar.enabled
    with P.progress(5, "reproduce", file=pipe) as bar:
        bar.write("thesis-lagrange4: 2 runs cached")             # messages still go out when the bar is quiet
    assert pipe.getvalue() == "thesis-lagrange4: 2 runs cached\n"
    tty = _Tty()
    with P.progress(None, "design", unit="start", file=tty) as bar:
        bar.update(3)
        bar.write("start 2 converged")
    text = tty.getvalue()
    assert bar.enabled and "design" in text and "start" in text and "start 2 converged\n" in text


def test_progress_bad_input(monkeypatch):
    monkeypatch.setenv(P.ENV, "yes")
    with pytest.raises(ConfigError, match=r"\$UNDERWALK_PROGRESS = 'yes': use 0"):
        P.progress(3, "x", file=io.StringIO())
    monkeypatch.delenv(P.ENV)
    with pytest.raises(ConfigError, match="progress total = -1"):
        P.progress(-1, "x")
