"""underwalk.viz on fake step results (no simulation): every function runs, files are written.

The fake results are duck-typed like a simulation result: the CTU 4-link
walker moving smoothly from the thesis's start posture (4.27 with knees at
-0.2/0.2) to its mirror end posture over 0.12 s, and a 2-link Acrobot.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

import underwalk as uw  # noqa: E402
from underwalk import viz  # noqa: E402
from underwalk.errors import ShapeError  # noqa: E402

Q_START = np.array([-0.1213, 3.6025, -0.2, 0.2])
Q_END = np.array([0.3390, 2.6787, -0.2, 0.2])


@dataclass
class FakeResult:
    model: object
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    error: np.ndarray
    derror: np.ndarray
    error_names: list
    events: list = field(default_factory=list)
    status: str = "foot_strike"
    message: str = "swing foot reached the ground"
    label: str = "fake"
    target_end: np.ndarray | None = None


def _fake(model, q_start, q_end, T, N, bump, label, status="foot_strike", target=True):
    t = np.linspace(0.0, T, N)
    u = t / T
    s = 3 * u ** 2 - 2 * u ** 3                       # smoothstep: zero velocity at both ends
    q = q_start[:, None] + (q_end - q_start)[:, None] * s
    q[-1] += bump * np.sin(np.pi * u)                  # swing-knee flexion lifts the foot
    dq = np.gradient(q, t, axis=1)
    m = model.n - 1
    tau = np.vstack([0.3 * (i + 1) * np.sin(2 * np.pi * u + i) for i in range(m)])
    k = m
    error = np.vstack([0.05 * (i + 1) * np.exp(-30 * t) * np.cos(40 * t) for i in range(k)])
    derror = np.gradient(error, t, axis=1)
    names = [f"{nm} - Phi_{nm}(q1)" for nm in model.coords.names[1:]]
    events = [SimpleNamespace(name=status, t=T, x=np.r_[q[:, -1], dq[:, -1]])]
    return FakeResult(model, t, q, dq, tau, error, derror, names, events, status,
                      f"fake {status} at t = {T} s", label, q_end.copy() if target else None)


def fake_four_link(bump=0.6, N=241, **kw):
    """CTU 4-link step of 0.12 s; ``bump=0`` skims (and ends) a few mm below the ground."""
    return _fake(uw.robots.four_link_ctu(), Q_START, Q_END, 0.12, N, bump,
                 kw.pop("label", f"fake four-link-ctu knee lift {bump}"), **kw)


def fake_acrobot(N=201, equal_legs=False, **kw):
    """Acrobot swinging link 2 from behind to ahead in 0.5 s, a compass-like step.

    Spong's Acrobot (default) has a 2 m link 2 under a 1 m link 1, so its
    "swing foot" stays about 1 m below the ground; ``equal_legs`` uses two
    1 m links, whose foot starts and ends on the ground.
    """
    model = uw.robots.acrobot(l2=1.0, lc2=0.5, I2=0.083) if equal_legs else uw.robots.acrobot()
    return _fake(model, np.array([-0.35, np.pi + 0.7]), np.array([0.35, np.pi - 0.7]), 0.5, N, 0.0,
                 kw.pop("label", "fake acrobot" + (" (equal legs)" if equal_legs else "")), **kw)


@pytest.fixture(scope="module")
def four():
    return fake_four_link()


@pytest.fixture(scope="module")
def acro():
    return fake_acrobot(status="time_limit", target=False)


@pytest.fixture(scope="module")
def compass():
    return fake_acrobot(equal_legs=True)


@pytest.fixture(autouse=True)
def _close_all():
    yield
    plt.close("all")


PLOTS = [viz.plot_angles, viz.plot_velocities, viz.plot_torques, viz.plot_tracking, viz.plot_foot, viz.step_strip]


@pytest.mark.parametrize("fn", PLOTS, ids=lambda f: f.__name__)
@pytest.mark.parametrize("which", ["four", "acro", "compass"])
def test_plots_run_and_accept_ax(fn, which, request):
    res = request.getfixturevalue(which)
    ax = fn(res)
    assert ax.has_data()
    fig, given = plt.subplots()
    assert fn(res, ax=given) is given and given.has_data()


def test_plot_lines_are_named_after_coordinates(four):
    ax = viz.plot_angles(four)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:4] == ["q1", "q2", "q3", "q4"] and "target end" in labels
    ax = viz.plot_torques(four)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["tau at q2", "tau at q3", "tau at q4"]
    assert "foot_strike" in ax.get_title()
    assert "[N m]" in ax.get_ylabel() and "[s]" in ax.get_xlabel()


def test_tracking_log_and_no_constraints(four, acro):
    ax = viz.plot_tracking(four, log=True)
    assert ax.get_yscale() == "log"
    viz.plot_tracking(four, rates=True)
    none = FakeResult(**{**acro.__dict__, "error": np.zeros((0, acro.t.size)), "derror": None, "error_names": []})
    assert viz.plot_tracking(none).texts  # says there is nothing to show


def test_foot_marks_penetration(four):
    skim = fake_four_link(bump=0.0)  # the straight swing leg goes below the ground
    ax = viz.plot_foot(skim)
    assert "below the ground" in [t.get_text() for t in ax.get_legend().get_texts()]
    ax = viz.plot_foot(four)
    assert "below the ground" in [t.get_text() for t in ax.get_legend().get_texts()]  # ends 2.6 mm below


def test_strip_frames_do_not_overlap(four):
    ax = viz.step_strip(four, frames=6)
    # the thick leg lines: 2 per frame (stance, swing)
    legs = [ln for ln in ax.get_lines() if ln.get_linewidth() >= 2.5 and len(ln.get_xdata()) >= 2
            and ln.get_color() in ("tab:blue", "tab:green")]
    assert len(legs) == 12
    spans = [(min(a.get_xdata().min(), b.get_xdata().min()), max(a.get_xdata().max(), b.get_xdata().max()))
             for a, b in zip(legs[::2], legs[1::2])]
    for (_lo0, hi0), (lo1, _hi1) in zip(spans, spans[1:]):
        assert hi0 < lo1
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--" and ln.get_color() == "black"]
    assert len(dashed) == 2  # the target end posture: stance and swing leg


def test_overlay_draws_in_place(four):
    ax = viz.step_strip(four, frames=5, overlay=True)
    xs = np.concatenate([ln.get_xdata() for ln in ax.get_lines() if ln.get_color() == "tab:blue"])
    assert xs.min() > -0.3 and xs.max() < 0.3  # all postures around the stance foot


def test_overview(four, acro):
    for r in (four, acro):
        fig = viz.plot_overview(r)
        assert len(fig.axes) >= 6 and r.status in fig._suptitle.get_text()


def test_bad_shapes_name_the_field(four):
    bad = FakeResult(**{**four.__dict__, "q": four.q.T})
    with pytest.raises(ShapeError, match="result.q.*state-major"):
        viz.plot_angles(bad)
    with pytest.raises(ValueError, match="frames"):
        viz.step_strip(four, frames=0)


def test_animation_gif_frames(tmp_path, four):
    p = viz.animate(four, tmp_path / "a.gif", fps=10, duration=1.2)
    with Image.open(p) as im:
        assert im.n_frames == 12
    p = viz.animate(four, tmp_path / "b.gif")  # defaults: 0.12 s x 20 slower at 30 fps
    with Image.open(p) as im:
        assert im.n_frames == 72
    assert not plt.get_fignums()  # nothing left open in pyplot


def _has_colour(rgb, colour, tol=40, least=50):
    return int((np.abs(rgb.astype(int) - np.array(colour)).sum(axis=-1) < tol).sum()) >= least


def test_animation_frames_show_the_legs(tmp_path, four):
    p = viz.animate(four, tmp_path / "a.gif", fps=10, duration=0.5)
    with Image.open(p) as im:
        for k in (0, im.n_frames - 1):
            im.seek(k)
            rgb = np.asarray(im.convert("RGB"))
            assert _has_colour(rgb, (31, 119, 180)) and _has_colour(rgb, (44, 160, 44))  # stance, swing
        assert _has_colour(rgb, (255, 0, 0))  # the last frame: the foot ends 2.6 mm below the ground


def test_animation_mp4_path_redraws_everything(tmp_path, four, monkeypatch):
    """The MP4 path (full redraws, no blitting) with a stand-in for ffmpeg."""
    from matplotlib.animation import AbstractMovieWriter

    frames = []

    class Recorder(AbstractMovieWriter):
        def setup(self, fig, outfile, dpi=None):
            self.fig, self.outfile, self.dpi = fig, outfile, dpi

        def grab_frame(self, **kw):
            self.fig.canvas.draw()
            frames.append(np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy())

        def finish(self):
            pass

    monkeypatch.setattr("shutil.which", lambda name: "/usr/bin/" + name)
    monkeypatch.setattr("underwalk.viz.animation.FFMpegWriter", Recorder)
    viz.animate(four, tmp_path / "a.mp4", fps=10, duration=0.4)
    assert len(frames) == 4
    assert _has_colour(frames[0], (31, 119, 180)) and _has_colour(frames[-1], (44, 160, 44))


def test_animation_formats(tmp_path, four, monkeypatch):
    with pytest.raises(ValueError, match=r"\.gif or \.mp4"):
        viz.animate(four, tmp_path / "a.avi")
    monkeypatch.setattr("shutil.which", lambda name: None)
    with pytest.raises(viz.AnimationWriterError, match="ffmpeg"):
        viz.animate(four, tmp_path / "a.mp4")


class Linear:
    """A family with the .evaluate interface: Phi linear in q1."""

    def __init__(self, a, b):
        self.a, self.b = np.asarray(a, float)[:, None], np.asarray(b, float)[:, None]

    def evaluate(self, q1):
        q1 = np.asarray(q1, float)
        Phi = self.a + self.b * q1
        return Phi, np.broadcast_to(self.b, Phi.shape), np.zeros_like(Phi)


def test_constraint_functions():
    fams = {"linear": Linear([3.2, -0.2, 0.2], [-2.0, 0.0, 0.0]),
            "callable": lambda q1: np.vstack([3.2 - 2 * q1, -0.2 + q1 ** 2, 0.2 + q1 ** 2])}
    q1 = np.linspace(-0.15, 0.35, 30)
    ref = (q1, np.vstack([3.2 - 2.1 * q1, -0.2 + 0.5 * q1 ** 2, 0.2 + 0.5 * q1 ** 2]))
    axes = viz.plot_constraint_functions(fams, (-0.15, 0.35), reference=ref)
    assert len(axes) == 3 and axes[0].get_xlabel() == "q1 [rad]"
    assert any(ln.get_color() == "red" for ln in axes[0].get_lines())
    fig, ax = plt.subplots()
    out = viz.plot_constraint_functions({"one": lambda q1: 3.0 - q1}, (-0.2, 0.2), coords=("q2",), ax=ax)
    assert out == [ax]
    with pytest.raises(ShapeError, match="constraint rows"):
        viz.plot_constraint_functions(fams, (-0.1, 0.1), coords=("q2",))


def test_comparison(four):
    other = fake_four_link(bump=0.9, N=200, label="other")
    other.t = other.t * 0.11 / 0.12
    other.events[0].t = 0.11
    figs = viz.plot_comparison([four, other])
    assert set(figs) == {"q12", "q34", "dq12", "dq34", "steps"}
    lines = figs["q12"].axes[0].get_lines()
    assert {ln.get_color() for ln in lines} >= {"black", "red"}
    acro_figs = viz.plot_comparison([fake_acrobot(), fake_acrobot(label="b")])
    assert set(acro_figs) == {"q12", "dq12", "steps"}


@pytest.mark.parametrize("which", ["four", "acro"])
def test_save_figures(tmp_path, which, request):
    res = request.getfixturevalue(which)
    # the 0.5 s Acrobot step at low resolution and frame rate: the test is about the files
    kw = dict(animation=dict(fps=10), dpi=60) if which == "acro" else {}
    paths = viz.save_figures(res, tmp_path, **kw)
    names = {p.name for p in paths}
    assert {"angles.png", "velocities.png", "torques.png", "tracking.png", "foot.png", "overview.png",
            "steps.png", "step.gif"} <= names
    for p in paths:
        assert p.exists() and os.path.getsize(p) > 1000
    with Image.open(tmp_path / "steps.png") as im:
        assert im.size[0] > 2 * im.size[1]  # a strip: wide
    assert not plt.get_fignums()
