"""Sampled-data control: the controller runs every T_s on estimated states; the plant integrates in between.

:class:`SampledPhase` is a continuous phase of the hybrid system under a
digital controller (Astrom & Wittenmark, Computer-Controlled Systems, ch. 2:
zero-order hold). At each sample instant ``t_k = t0 + k T_s``:

1. the sensor (:class:`underwalk.control.sensors.Sensor`) turns the true state
   into the estimate ``(q_est, dq_est)`` (quantization, noise, velocity estimation);
2. the controller (any :class:`underwalk.control.Controller`) computes the
   command ``tau_c = controller(t_k, q_est, dq_est)``;
3. the actuator (:class:`underwalk.control.actuators.Actuator`) saturates it to
   the motor torque ``tau_m``; with ``delay_samples = 1`` the torque applied on
   ``[t_k, t_{k+1})`` is the one computed at ``t_{k-1}`` (one sample of
   computation delay; on the first interval of a run the one computed at ``t_0``);
4. a compiled phase of the plant with the torque held (plus the actuator's
   friction and reflected rotor inertia, :class:`~underwalk.control.actuators.HeldTorque`)
   integrates to ``t_{k+1}`` (:meth:`PhaseSimulator.run` with ``t_max = t_{k+1}``):
   the guards locate exactly inside each interval.

The loop is bounded: at most ``ceil((t_max - t0) / T_s)`` intervals, and
``Settings.max_points`` stored points over the run (then ``diverged``, as a
continuous phase that uses up its steps); it ends with the status of the
interval that stopped it (a guard, ``time_limit`` at ``t_max``, ``diverged``,
or ``singular`` when the controller's health number at a sample is below
``singular_tol``).

Guards at interval boundaries: the first interval keeps the guards' start
checks (``at_start``: a run that starts past a guard ends at once); later
intervals have them off, since their start is the previous interval's end, where
a crossing was already judged (``g <= 0`` at an interval's end is a crossing
of that interval; the next starts with ``g_old = g <= 0`` and cannot cross again).

The sample grid restarts at each run's ``t0`` (each step of a walk): the impact
triggers a sample. Each sample instant inside a run is stored twice, with the
torque before and after the jump (the left and right limits of the zero-order
hold), so the stored torque trace is the staircase itself.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from ..control.actuators import Actuator, HeldTorque
from ..control.python import PythonController
from ..control.sensors import Sensor
from ..errors import ParameterError
from ..model.dynamics import _vec
from .phase import PhaseRun, PhaseSimulator, Settings

__all__ = ["SampledPhase", "SampledRun", "perturbed_plant", "realloop_parts", "realloop_phase", "parts_path",
           "child_seeds", "REALLOOP_KEYS", "REALLOOP_FLAGS", "MIN_PERIOD", "MAX_PERIOD"]

#: the largest sample period accepted [s] (a walking step lasts 0.1-1 s)
MAX_PERIOD = 0.1
#: the smallest [s]: 10 MHz, beyond any robot's controller (each sample costs ~0.1 ms of simulation)
MIN_PERIOD = 1e-7
#: runs kept in SampledPhase.history and .traces (a step map called many times must not grow without bound)
MAX_HISTORY = 10_000
MAX_TRACES = 50
#: the most stored points of one interval (an interval of 1 ms at the 1e-14 s minimal step would need 1e11)
_INTERVAL_POINTS = 20_000


@dataclass
class SampledRun(PhaseRun):
    """A :class:`PhaseRun` of a sampled loop, with what happened at the samples.

    Extra attributes (K samples)
    ----------------------------
    samples : ndarray (K,)
        Sample instants [s].
    tau_cmd, tau_motor : ndarray (m, K)
        The controller's command and the motor torque held from that sample (after saturation
        and delay) [N m]. ``tau`` of the PhaseRun is the applied joint torque (motor torque
        minus friction) at the stored points.
    q_est, dq_est, dq_true : ndarray (n, K)
        The controller's estimates and the true velocity at the samples.
    saturated : ndarray (m, K) bool
        Which joints' commands exceeded their limit.
    """

    samples: np.ndarray = field(default_factory=lambda: np.empty(0))
    tau_cmd: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    tau_motor: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    q_est: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    dq_est: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    dq_true: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    saturated: np.ndarray = field(default_factory=lambda: np.empty((0, 0), dtype=bool))

    @property
    def saturated_samples(self) -> int:
        """Samples at which at least one joint's command was clipped."""
        return int(np.any(self.saturated, axis=0).sum()) if self.saturated.size else 0


class _Evaluator:
    """``(tau, health)`` of a controller at one state, through its compiled core when it has one.

    The same compiled ``control`` function as :meth:`Controller.__call__` (bit for bit), without
    the per-call allocations; a :class:`PythonController` (or one without a model) is called as
    ``controller(t, q, dq)`` with health 1 (nan when a torque is not finite).
    """

    def __init__(self, controller, n: int, m: int):
        self.controller = controller
        self.n = n
        self.fast = controller.model is not None and not isinstance(controller, PythonController)
        if self.fast:
            self.mod = controller._module()
            self.cd = controller._data_cached(controller.model)
            self.ws = self.mod.make_work(self.cd)
            self.D = np.empty((n, n))
            self.h = np.empty(n)
            self.tau = np.empty(m)
            self.x = np.empty(2 * n)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, float]:
        if not self.fast:
            tau = np.asarray(self.controller(t, q, dq), dtype=np.float64).reshape(-1)
            return tau, (1.0 if np.all(np.isfinite(tau)) else math.nan)
        n = self.n
        self.x[:n] = q
        self.x[n:] = dq
        r = self.mod.control(float(t), self.x, self.cd, self.ws, self.D, self.h, self.tau)
        return self.tau.copy(), float(r)

    def outputs_along(self, T: np.ndarray, X: np.ndarray):
        """The controller's outputs, rates and decoupling term at the true states (k, N), (k, N), (N,)."""
        npts = T.size
        if not self.fast:
            return np.empty((0, npts)), np.empty((0, npts)), np.full(npts, math.nan)
        mod, cd, ws = self.mod, self.cd, self.ws
        k = int(mod.n_outputs(cd))
        E = np.empty((k, npts))
        dE = np.empty((k, npts))
        den = np.empty(npts)
        y = np.empty(k)
        dy = np.empty(k)
        for j in range(npts):
            x = np.ascontiguousarray(X[:, j])
            mod.control(float(T[j]), x, cd, ws, self.D, self.h, self.tau)
            den[j] = mod.outputs(float(T[j]), x, cd, ws, y, dy)
            E[:, j] = y
            dE[:, j] = dy
        return E, dE, den


class SampledPhase:
    """A continuous phase under a sampled-data controller (see the module docstring).

    Parameters
    ----------
    plant : Model
        The true robot (may differ from the controller's model: model error).
    controller : Controller
        Any :mod:`underwalk.control` controller, called as ``controller(t, q_est, dq_est)``.
    guards : sequence of Guard
    settings : Settings
    slope : float
        Ground slope [rad].
    rate : float
        The sample period T_s [s] (1e-3: a 1 kHz controller), in [1e-7, 0.1].
    delay_samples : {0, 1}
        Samples of computation delay.
    sensor : Sensor, optional
        Default: the true state.
    actuator : Actuator, optional
        Default: the command is the torque.
    phase : array (n,), optional
        ``c`` of the phase guards; default: the controller's.
    """

    def __init__(self, plant, controller, guards, settings: Settings | None = None, *, slope: float = 0.0,
                 rate: float = 1e-3, delay_samples: int = 0, sensor: Sensor | None = None,
                 actuator: Actuator | None = None, phase=None):
        settings = settings or Settings()
        if isinstance(rate, bool) or not isinstance(rate, (int, float, np.floating)) or not math.isfinite(rate) \
                or not MIN_PERIOD <= rate <= MAX_PERIOD:
            raise ParameterError(f"rate = {rate!r} s: the sample period T_s in seconds, in [{MIN_PERIOD:g}, {MAX_PERIOD:g}]"
                                 " (1e-3 s = 1 kHz)")
        if delay_samples not in (0, 1) or isinstance(delay_samples, bool):
            raise ParameterError(f"delay_samples = {delay_samples!r}: 0 or 1")
        if controller.model is not None and controller.model.kernel_path != plant.kernel_path:
            raise ParameterError("the controller's model must have the same structure as the plant")
        self.plant, self.controller, self.settings = plant, controller, settings
        self.period = float(rate)
        self.delay = int(delay_samples)
        self.sensor = sensor or Sensor(plant.n)
        if self.sensor.n != plant.n:
            raise ParameterError(f"the sensor has {self.sensor.n} coordinates, {plant.name} has {plant.n}")
        self.actuator = actuator or Actuator(plant.m)
        self.held = HeldTorque(plant, self.actuator)
        c = phase if phase is not None else getattr(controller, "phase", None)
        guards = list(guards)
        inner = replace(settings, max_points=min(settings.max_points, _INTERVAL_POINTS))
        self.first = PhaseSimulator(plant, self.held, guards, inner, slope=slope, phase=c)
        self.rest = PhaseSimulator(plant, self.held, [replace(g, at_start=0) for g in guards], inner, slope=slope,
                                   phase=c)
        self.evaluate = _Evaluator(controller, plant.n, plant.m)
        self.reset_history()

    def describe(self) -> dict:
        """The loop's settings, JSON-ready."""
        return {"rate": self.period, "delay_samples": self.delay, "sensor": self.sensor.describe(),
                "actuator": self.actuator.describe()}

    def report(self) -> dict:
        """Totals over the runs since construction (or :meth:`reset_history`), JSON-ready.

        ``saturated_per_run`` lists the last :data:`MAX_HISTORY` runs; the totals cover all.
        """
        tot = self._totals
        return {**self.describe(), "runs": tot["runs"], "samples": tot["samples"],
                "saturated_samples": tot["saturated"], "saturated_per_run": [r["saturated_samples"] for r in self.history],
                "peak_command": tot["peak"].tolist(), "max_velocity_estimate_error": tot["dq_err"],
                "max_output_error": tot["out_err"]}

    def reset_history(self) -> None:
        """Forget the runs (totals, history and traces)."""
        #: per run (the last MAX_HISTORY): samples, saturated samples, peak |command| per joint, max |dq_est - dq|,
        #: max |constraint error|
        self.history: deque = deque(maxlen=MAX_HISTORY)
        #: per run (the last MAX_TRACES): (samples (K,), tau_cmd (m, K), tau_motor (m, K), dq_est (n, K),
        #: dq_true (n, K)) for the plots
        self.traces: deque = deque(maxlen=MAX_TRACES)
        self._totals = {"runs": 0, "samples": 0, "saturated": 0, "peak": np.zeros(self.plant.m), "dq_err": math.nan,
                        "out_err": math.nan}

    def run(self, q0, dq0, t_max: float, t0: float = 0.0) -> SampledRun:
        """Run the sampled loop from ``(q0, dq0)`` at ``t0`` to a stopping guard or ``t_max`` [s]."""
        n, m = self.plant.n, self.plant.m
        q0 = _vec(q0, n, "q0")
        dq0 = _vec(dq0, n, "dq0")
        if not (math.isfinite(t0) and math.isfinite(t_max) and t_max > t0):
            raise ParameterError(f"t_max = {t_max!r} s: must be finite and > t0 = {t0!r}")
        T_s = self.period
        k_max = max(1, math.ceil((t_max - t0) / T_s - 1e-9))     # intervals; the last one ends at t_max
        self.sensor.reset(q0, dq0, T_s)
        x = np.concatenate([q0, dq0])
        t = float(t0)
        ts, xs, taus, acc, events = [], [], [], [], []
        S_t, S_c, S_m, S_q, S_dq, S_dt, S_sat = [], [], [], [], [], [], []
        stats = {"nfev": 0, "accepted": 0, "rejected": 0}
        points = 0
        status, code = "time_limit", 5
        prev = None
        hold = self.held.hold
        for k in range(k_max):
            q, dq = x[:n], x[n:]
            qe, dqe = self.sensor.measure(q, dq)
            tau_c, r = self.evaluate(t, qe, dqe)
            if tau_c.shape != (m,):
                raise ParameterError(f"{self.controller.name}: returned {tau_c.size} torques, the plant has {m}")
            if not (math.isfinite(r) and np.all(np.isfinite(tau_c))):
                status, code = "diverged", 9
            elif abs(r) < self.settings.singular_tol:
                status, code = "singular", 7
            tau_m, sat = self.actuator.apply(tau_c)
            applied = tau_m if (self.delay == 0 or prev is None) else prev
            prev = tau_m
            S_t.append(t)
            S_c.append(tau_c)
            S_m.append(applied.copy())
            S_q.append(qe)
            S_dq.append(dqe)
            S_dt.append(dq.copy())
            S_sat.append(sat)
            if status != "time_limit":
                if not ts:      # stopped at the first sample: one stored point
                    ts.append(np.array([t]))
                    xs.append(x[:, None].copy())
                    taus.append(np.full((m, 1), math.nan))
                    acc.append(np.full((n, 1), math.nan))
                break
            hold[:] = applied
            t_next = t0 + (k + 1) * T_s if k + 1 < k_max else t_max
            sim = self.first if k == 0 else self.rest
            run = sim.run(x[:n], x[n:], t_next, t)
            ts.append(run.t)
            xs.append(run.x)
            taus.append(run.tau)
            acc.append(run.ddq)
            events.extend(run.events)
            for key in stats:
                stats[key] += run.stats[key]
            points += run.t.size
            status, code = run.status, run.code
            if status != "time_limit":
                break
            if points > self.settings.max_points:
                status, code = "diverged", 8
                stats["step_limit"] = True
                break
            x = run.x[:, -1].copy()
            t = float(run.t[-1])
            if t_next >= t_max:
                break
        T = np.concatenate(ts)
        X = np.concatenate(xs, axis=1)
        U = np.concatenate(taus, axis=1)
        A = np.concatenate(acc, axis=1)
        E, dE, den = self.evaluate.outputs_along(T, X)
        sat = np.array(S_sat, dtype=bool).T.reshape(m, -1)
        stats["samples"] = len(S_t)
        out = SampledRun(T, X, U, E, dE, den, A, events, status, code, stats,
                         samples=np.array(S_t), tau_cmd=np.array(S_c).T.reshape(m, -1),
                         tau_motor=np.array(S_m).T.reshape(m, -1), q_est=np.array(S_q).T.reshape(n, -1),
                         dq_est=np.array(S_dq).T.reshape(n, -1), dq_true=np.array(S_dt).T.reshape(n, -1),
                         saturated=sat)
        stats["saturated_samples"] = out.saturated_samples
        err = np.abs(out.dq_est - out.dq_true)
        self.history.append({"samples": len(S_t), "saturated_samples": out.saturated_samples,
                             "peak_command": np.abs(out.tau_cmd).max(axis=1) if S_t else np.zeros(m),
                             "max_dq_error": float(err.max()) if err.size and np.all(np.isfinite(err)) else math.nan,
                             "max_output_error": float(np.abs(E).max()) if E.size else math.nan})
        self.traces.append((out.samples, out.tau_cmd, out.tau_motor, out.dq_est, out.dq_true))
        rec = self.history[-1]
        tot = self._totals
        tot["runs"] += 1
        tot["samples"] += rec["samples"]
        tot["saturated"] += rec["saturated_samples"]
        tot["peak"] = np.maximum(tot["peak"], rec["peak_command"])
        tot["dq_err"] = _nanmax([tot["dq_err"], rec["max_dq_error"]])
        tot["out_err"] = _nanmax([tot["out_err"], rec["max_output_error"]])
        return out


def _nanmax(vals) -> float:
    vals = [v for v in vals if math.isfinite(v)]
    return max(vals) if vals else math.nan


def perturbed_plant(model, tol: float, seed: int | None = None, name: str | None = None):
    """A copy of ``model`` with each link parameter scaled by ``(1 + eps)``, ``eps ~ U(-tol, tol)``.

    Length, mass, centre of mass and inertia of every link get their own ``eps``
    (numpy ``Generator(PCG64(seed))``; ``tol = 0`` returns ``model`` itself).
    The walker stays symmetric (the legs swap at each impact): on the path from
    the stance foot to the swing foot (a chain: every link), the ``i``-th link
    and the ``i``-th from the end are the same part and get the same error (the
    second is the first read from its other end); a middle link (odd path)
    keeps its centre of mass at mid-length. Links off the path (a torso) get
    errors of their own, drawn after the path's. The centre of mass is clipped
    to the link. Gravity, the tree, the actuation and the motor map are
    unchanged.
    """
    from ..model.params import Link

    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (math.isfinite(tol) and 0 <= tol < 1):
        raise ParameterError(f"plant_error = {tol!r}: a relative tolerance in [0, 1)")
    if tol == 0:
        return model
    rng = np.random.default_rng(seed)
    links = list(model.params.links)
    path = list(model.params.path())
    n = len(path)
    new = list(links)
    for i in range((n + 1) // 2):
        j, k = path[i], path[n - 1 - i]
        lk = links[j]
        e = rng.uniform(-tol, tol, 4)
        L = lk.length * (1 + e[0])
        com = L / 2 if j == k else min(max(lk.com * (1 + e[2]), 0.0), L)
        a = Link(L, lk.mass * (1 + e[1]), com, lk.inertia * (1 + e[3]), lk.name)
        new[j] = a
        if k != j:
            new[k] = a.reversed(links[k].name)
    for j in sorted(set(range(len(links))) - set(path)):
        lk = links[j]
        e = rng.uniform(-tol, tol, 4)
        L = lk.length * (1 + e[0])
        new[j] = Link(L, lk.mass * (1 + e[1]), min(max(lk.com * (1 + e[2]), 0.0), L), lk.inertia * (1 + e[3]), lk.name)
    params = replace(model.params, links=tuple(new))     # the same tree, actuation and motor map
    return model.with_params(params, name or f"{model.name} (perturbed {tol:g}, seed {seed})")


# --- the [realloop] table of a scenario (underwalk.scenario checks it with these; underwalk.walking reads it)

def _scalar_or_list(lo: float = 0.0, lo_open: bool = False, unit: str = ""):
    from .. import _validate as V

    def check(what, v):
        if isinstance(v, list):
            arr = V.vector(v, what, max_len=64)
            for i, x in enumerate(arr):
                V.number(float(x), f"{what}[{i}]", lo=lo, lo_open=lo_open, unit=unit)
        else:
            V.number(v, what, lo=lo, lo_open=lo_open, unit=unit)
    return check


def _check_rate(what, v):
    from .. import _validate as V

    V.number(v, what, lo=MIN_PERIOD, hi=MAX_PERIOD, unit="s (the sample period T_s; 1e-3 s = 1 kHz)")


def _check_counts(what, v):
    _scalar_or_list(lo=1.0)(what, v)
    vals = v if isinstance(v, list) else [v]
    if any(float(x) > 2.0 ** 60 for x in vals):
        from ..errors import ConfigError

        raise ConfigError(f"{what} = {vals!r}: at most 2^60 counts per revolution")


def _check_int(lo, hi):
    from .. import _validate as V

    return lambda what, v: V.integer(v, what, lo=lo, hi=hi)


def _check_estimator(what, v):
    from .. import _validate as V
    from ..control.sensors import ESTIMATORS

    V.choice(v, what, tuple(ESTIMATORS))


def _num(what, v, unit):
    from .. import _validate as V

    V.number(v, what, lo=0.0, lo_open=True, unit=unit)


def _check_path(what, v):
    from ..errors import ConfigError

    if not isinstance(v, str) or not v.strip():
        raise ConfigError(f"{what} = {v!r}: must be the path of a parts file (a non-empty string)")


def _check_plant_error(what, v):
    from .. import _validate as V

    V.number(v, what, lo=0.0, hi=0.5)


#: keys of [realloop] and their checks ``check(what, value)``; one number or one per joint where it says so
REALLOOP_KEYS = {
    "rate": _check_rate,                                       # sample period T_s [s]
    "delay": _check_int(0, 1),                                 # samples of computation delay
    "counts": _check_counts,                                   # encoder counts per revolution (per coordinate)
    "noise_std": _scalar_or_list(unit="rad"),                  # additive Gaussian noise on q (per coordinate)
    "velocity": _check_estimator,                              # velocity estimator (control.sensors.ESTIMATORS)
    "cutoff": lambda w, v: _num(w, v, "Hz"),                   # lowpass / butterworth cut-off
    "filter_order": _check_int(1, 8),                          # butterworth order
    "max_torque": _scalar_or_list(lo=0.0, lo_open=True, unit="N m"),
    "gear_ratio": _scalar_or_list(lo=0.0, lo_open=True),
    "torque_constant": _scalar_or_list(lo=0.0, lo_open=True, unit="N m/A"),
    "max_current": _scalar_or_list(lo=0.0, lo_open=True, unit="A"),
    "rotor_inertia": _scalar_or_list(unit="kg m^2"),
    "viscous": _scalar_or_list(unit="N m s/rad"),
    "coulomb": _scalar_or_list(unit="N m"),
    "coulomb_velocity": lambda w, v: _num(w, v, "rad/s"),      # of the smoothed Coulomb law
    "plant_error": _check_plant_error,                         # relative tolerance of each link parameter
    "seed": _check_int(0, 2 ** 63 - 1),                        # seeds the plant error and the noise
    "plant_parts": _check_path,                                # a parts file for the plant (relative: to the scenario)
}


def child_seeds(seed: int | None) -> tuple[int | None, int | None]:
    """Independent seeds ``(plant_error, noise)`` from one ``seed`` (numpy SeedSequence.spawn)."""
    if seed is None:
        return None, None
    a, b = np.random.SeedSequence(int(seed)).spawn(2)
    return int(a.generate_state(1, np.uint64)[0] >> np.uint64(1)), int(b.generate_state(1, np.uint64)[0] >> np.uint64(1))


def parts_path(value: str, base_dir=None):
    """The path of ``plant_parts``: absolute, or relative to ``base_dir`` (the scenario file's folder)."""
    from pathlib import Path

    p = Path(value).expanduser()
    return p if (p.is_absolute() or base_dir is None) else Path(base_dir) / p


def realloop_parts(table: dict, model, base_dir=None):
    """From a checked [realloop] table: ``(plant, sensor, actuator, rate, delay)`` for ``model`` (nominal).

    ``plant`` is the ``plant_parts`` file's robot (same structure; ``model`` without one), then
    ``perturbed_plant(plant, plant_error, seed_1)``; the sensor's noise has seed_2 (:func:`child_seeds`
    of ``seed``).
    """
    t = dict(table)
    s_plant, s_noise = child_seeds(t.get("seed"))
    tol = float(t.get("plant_error", 0.0))
    plant = model
    if t.get("plant_parts"):
        from ..robots.parts import load_parts

        path = parts_path(t["plant_parts"], base_dir)
        spec = load_parts(path)
        try:
            plant = model.with_params(spec.chain_params(), name=f"{model.name} (plant: {path.name})")
        except ParameterError as exc:
            raise ParameterError(f"realloop.plant_parts = {str(path)!r}: {exc} (the plant must have the"
                                 f" controller model's {model.n} links and actuation)") from None
    plant = perturbed_plant(plant, tol, s_plant) if tol > 0 else plant
    sensor = Sensor(model.n, counts=t.get("counts"), noise_std=t.get("noise_std"), seed=s_noise,
                    estimator=t.get("velocity", "true"), cutoff=float(t.get("cutoff", 50.0)),
                    order=int(t.get("filter_order", 2)))
    keys = ("max_torque", "gear_ratio", "torque_constant", "max_current", "rotor_inertia")
    actuator = Actuator(model.m, **{k: t[k] for k in keys if k in t}, viscous=t.get("viscous", 0.0),
                        coulomb=t.get("coulomb", 0.0), coulomb_velocity=float(t.get("coulomb_velocity", 0.01)))
    return plant, sensor, actuator, float(t.get("rate", 1e-3)), int(t.get("delay", 0))


#: the command-line flag of each [realloop] key that has one (underwalk walk / robustness)
REALLOOP_FLAGS = {"rate": "--rate", "delay": "--delay", "counts": "--quantization", "noise_std": "--noise",
                  "velocity": "--velocity", "max_torque": "--max-torque", "plant_error": "--plant-error",
                  "seed": "--seed"}


def realloop_phase(table: dict, model, controller, stop, settings: Settings, slope: float,
                   overrides: dict | None = None, source: str | None = None):
    """The plant (perturbed or nominal) and the :class:`SampledPhase` of a [realloop] table.

    ``overrides`` (key -> value, from the command line) are checked with the file's
    rules, named by their flag, and win over the table. ``source``: the scenario file
    (a relative ``plant_parts`` is read from its folder).
    """
    from .guards import stop_guards

    for key, val in (overrides or {}).items():
        if key not in REALLOOP_KEYS:
            raise ParameterError(f"unknown realloop option {key!r} (allowed: {', '.join(REALLOOP_KEYS)})")
        REALLOOP_KEYS[key](REALLOOP_FLAGS.get(key, key), val)
    table = {**table, **(overrides or {})}
    from pathlib import Path

    base_dir = Path(source).parent if source and not str(source).startswith("<") else None
    plant, sensor, actuator, rate, delay = realloop_parts(table, model, base_dir)
    phase = SampledPhase(plant, controller, stop_guards(plant, stop), settings, slope=slope, rate=rate,
                         delay_samples=delay, sensor=sensor, actuator=actuator)
    phase.table = table
    return plant, phase
