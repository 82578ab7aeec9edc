"""One continuous phase of the hybrid system: the plant under a controller until a guard stops it.

:class:`PhaseSimulator` fixes the plant, the controller, the guards, the ground
and the integrator settings once (packing arrays, loading the compiled module);
:meth:`PhaseSimulator.run` then costs the integration and little else. The
integrator is Dormand-Prince 5(4) with Shampine's dense output and the step-size
control of scipy's RK45, compiled with the controller; events are located on the
dense output (Illinois). Every run ends with a status code (``ST_*`` of the
template), mapped to the status vocabulary by :data:`underwalk.hybrid.guards.STATUS_CODES`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..model.dynamics import _vec
from .compiled import phase_module
from .guards import EVENT_NAMES, STATUS_CODES, guard_table

__all__ = ["PhaseSimulator", "PhaseRun", "Settings", "phase_message", "BatchRun", "batch_signature", "run_phase_batch"]

_SCUFF = next(code for code, name in EVENT_NAMES.items() if name == "scuff")


@dataclass(frozen=True)
class Settings:
    """Integrator settings and bounds of a phase.

    Parameters
    ----------
    rtol, atol : float
        Tolerances (scipy's error norms of RK45 and DOP853).
    method : {"auto", "DP5", "DOP853"}
        Dormand-Prince 5(4) (scipy's RK45, Shampine's dense output) or 8(5,3)
        (scipy's DOP853, 7th-degree dense output, 3 extra evaluations only on
        steps where a guard crosses). ``auto`` takes DOP853 where it is
        cheaper: ``rtol < 1e-10`` or ``max_step >= 0.02`` s. Measured
        (docs/benchmarks.md): a thesis step at rtol 1e-9 costs DP5 727
        evaluations and DOP853 460 without a step cap, but 772 with the
        thesis's ``max_step = 2e-3`` (the cap, not the error, limits DOP853's
        steps); at rtol 1e-12 DOP853 needs 3x fewer.
    max_step : float
        Largest step [s] (keeps stored trajectories fine enough to plot).
    max_points : int
        Bound on accepted steps per phase; reaching it ends the phase as ``diverged``.
    max_velocity : float
        ``diverged`` when any |dq| exceeds it [rad/s].
    singular_tol : float
        ``singular`` when the controller's health number falls below it.
    min_step : float
        ``diverged`` when the step size collapses below it [s].
    """

    rtol: float = 1e-9
    atol: float = 1e-9
    method: str = "auto"
    max_step: float = 2e-3
    max_points: int = 200_000
    max_velocity: float = 200.0
    singular_tol: float = 1e-6
    min_step: float = 1e-14

    @property
    def integrator(self) -> str:
        """The integrator used: ``DP5`` or ``DOP853`` (``auto`` resolved)."""
        if self.method != "auto":
            return self.method
        return "DOP853" if (self.rtol < 1e-10 or self.max_step >= 0.02) else "DP5"

    def __post_init__(self) -> None:
        for nm in ("rtol", "atol", "max_step", "max_velocity", "min_step"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{nm} = {v!r}: must be a finite number > 0")
        if self.method not in ("auto", "DP5", "DOP853"):
            raise ParameterError(f"method = {self.method!r}: 'auto', 'DP5' or 'DOP853'")
        if not (self.singular_tol >= 0 and math.isfinite(self.singular_tol)):
            raise ParameterError(f"singular_tol = {self.singular_tol!r}: must be finite and >= 0")
        if isinstance(self.max_points, bool) or not isinstance(self.max_points, (int, np.integer)) \
                or not 2 <= self.max_points <= 50_000_000:
            raise ParameterError(f"max_points = {self.max_points!r}: an int in 2..50,000,000")


@dataclass
class PhaseRun:
    """Raw output of one phase (arrays are state-major like scipy's ``y``)."""

    t: np.ndarray             # (N,) [s]
    x: np.ndarray             # (2n, N)
    tau: np.ndarray           # (m, N) [N m]
    error: np.ndarray         # (k, N) controlled outputs
    derror: np.ndarray        # (k, N) their rates
    decoupling: np.ndarray    # (N,)
    ddq: np.ndarray           # (n, N) the plant's accelerations
    events: list              # (name, t, x) tuples
    status: str
    code: int                 # the integrator's ST_* code (which kind of "diverged", ...)
    stats: dict


def _writable(cd: tuple) -> tuple:
    """``cd`` with each read-only array replaced by a writable copy (a read-only array never changes, so the
    copy misses nothing); writable arrays and other items are kept as they are."""
    return tuple(np.array(a) if isinstance(a, np.ndarray) and not a.flags.writeable else a for a in cd)


class PhaseSimulator:
    """A prepared continuous phase.

    Parameters
    ----------
    plant : Model
    controller : Controller
        A plug-in of :mod:`underwalk.control` (its model must have the plant's structure).
    guards : sequence of Guard
    settings : Settings
    slope : float
        Ground slope [rad], the ground descending in +x.
    phase : array (n,), optional
        ``c`` of the phase guards (``theta = c . q``); default: the controller's, else q1.
    """

    def __init__(self, plant, controller, guards, settings: Settings | None = None, *, slope: float = 0.0,
                 phase=None):
        settings = settings or Settings()
        if controller.model is not None and controller.model.kernel_path != plant.kernel_path:
            raise ParameterError("the controller's model must have the same structure as the plant")
        if not (math.isfinite(slope) and abs(slope) < math.pi / 2):
            raise ParameterError(f"slope = {slope!r} rad: must be finite with |slope| < pi/2")
        self.plant, self.controller, self.guards, self.settings = plant, controller, list(guards), settings
        self.slope = float(slope)
        c = phase if phase is not None else getattr(controller, "phase", None)
        if c is None:
            c = np.zeros(plant.n)
            c[0] = 1.0
        self.c = np.array(c, dtype=np.float64)   # a private, writable copy (see self.pp below)
        self.ground = np.array([math.cos(self.slope), math.sin(self.slope)])
        self.gk, self.gp = guard_table(self.guards)
        if not self.guards:
            self.gk[0, 2] = 0     # one inactive row: the compiled code wants a non-empty table
        self.lim = np.array([settings.max_velocity, settings.singular_tol, settings.min_step])
        self.act = np.array(plant.actuated_indices, dtype=np.int64)
        # the plant's parameters and the controller's data as the compiled code gets them: the read-only
        # arrays among them (a model's parameters are read-only) as writable private copies, which the
        # compiled code only reads. numba types a read-only array apart from a writable one, and the batch
        # gives each run writable copies, so this way the batch calls the very specialization of simulate
        # (and of the trial step) that single runs compiled and cached instead of compiling a second one
        # (docs/benchmarks.md). Writable arrays stay shared: the sampled loop writes its held torque into
        # one between calls.
        self.pp = np.array(plant.p, dtype=np.float64)
        self.cd = _writable(controller.data(plant))
        self.same = bool(controller.reuses_plant(plant))
        self.mod = phase_module(plant, controller)

    def integrate(self, x0, t0: float, t_max: float):
        """The raw compiled call: (n_points, T, X, status code, n_events, EC, ET, EX, EG, stats, U, FXY)."""
        return self._simulate(x0, t0, t_max, False)[:12]

    def _simulate(self, x0, t0: float, t_max: float, with_outputs: bool):
        """The compiled simulate; with ``with_outputs`` also the torques, outputs, decoupling term and
        accelerations at the stored points (its last five results)."""
        s = self.settings
        # one compiled function per integrator: a build compiles only the one it runs
        simulate = self.mod.simulate_dp5 if s.integrator == "DP5" else self.mod.simulate_dop853
        return self._compiled(simulate, x0, float(t0), float(t_max), s.rtol, s.atol, 0.0, s.max_step,
                              self.pp, self.same, self.act, self.cd, self.c, self.ground, self.gk, self.gp,
                              self.lim, s.max_points, 64, bool(with_outputs))

    def _compiled(self, fn, *args):
        """fn(*args), numba's compile errors of a user's template said as one message naming the file."""
        from numba.core.errors import NumbaError

        try:
            return fn(*args)
        except NumbaError as exc:
            err = self.controller.compile_error(exc)
            if err is None:
                raise
            raise err from None

    def run(self, q0, dq0, t_max: float, t0: float = 0.0) -> PhaseRun:
        """Integrate from ``(q0, dq0)`` at ``t0`` to a stopping guard or ``t_max`` [s]."""
        n = self.plant.n
        x0 = np.concatenate([_vec(q0, n, "q0"), _vec(dq0, n, "dq0")])
        if not (math.isfinite(t_max) and t_max > t0):
            raise ParameterError(f"t_max = {t_max!r} s: must be finite and > t0 = {t0!r}")
        npts, T, X, code, nev, EC, ET, EX, EG, st, _U, _FXY, U, E, dE, den, A = self._simulate(x0, t0, t_max, True)
        T = T[:npts].copy()
        Xs = np.ascontiguousarray(X[:npts])
        code = int(code)
        events = [(EVENT_NAMES[int(EC[i])], float(ET[i]), EX[i].copy()) for i in range(nev)]
        stats = {"nfev": int(st[0]), "accepted": int(st[1]), "rejected": int(st[2])}
        if code == 8:
            stats["step_limit"] = True
        return PhaseRun(T, Xs.T.copy(), U, E, dE, den, A, events, STATUS_CODES[code], code, stats)


def phase_message(run: PhaseRun, settings: Settings) -> str:
    """A sentence saying why a phase ended (which guard, which bound, what went non-finite)."""
    t = float(run.t[-1])
    last = run.events[-1][0] if run.events else ""
    x = run.x[:, -1]
    n = x.size // 2
    vmax = float(np.abs(x[n:]).max()) if np.all(np.isfinite(x)) else math.inf
    texts = {
        "foot_strike": f"foot strike at t = {t:.6f} s",
        "phase_end": f"the phase variable reached its end at t = {t:.6f} s",
        "scuff": f"the swing foot went below the ground before the strike window at t = {t:.6f} s",
        "fall": (f"fell at t = {t:.6f} s: " + ("the hip dropped below its minimum height" if last == "fall_hip"
                                               else "the phase variable turned back")),
        "time_limit": f"the time limit was reached at t = {t:.6f} s before the step ended",
        "singular": f"the controller became singular (decoupling term ~ 0) at t = {t:.6f} s",
    }
    if run.status in texts:
        return texts[run.status]
    why = {8: f"the bound of {settings.max_points} integrator steps was used up",
           9: "the state or the controller's torques became non-finite (overflow)",
           10: "the step size collapsed below the minimal step",
           11: f"max |dq| = {vmax:.4g} rad/s exceeded max_velocity = {settings.max_velocity:g}"}.get(run.code, "")
    return f"diverged at t = {t:.6f} s: {why}" if why else f"{run.status} at t = {t:.6f} s"


@dataclass
class BatchRun:
    """Raw outputs of R phases run in one compiled call (:func:`run_phase_batch`), one row per run.

    The metrics are those of :meth:`underwalk.sim.result.StepResult.metrics`, computed by the same
    compiled functions at the same stored points (equal bit for bit); arrays are run-major.
    """

    code: np.ndarray              # (R,) the integrator's ST_* codes
    status: list                  # (R,) statuses of the vocabulary
    npts: np.ndarray              # (R,) stored points
    n_events: np.ndarray
    last_event: list              # (R,) name of the last event ("" if none)
    nfev: np.ndarray
    accepted: np.ndarray
    rejected: np.ndarray
    t_end: np.ndarray             # [s]
    step_length: np.ndarray       # swing-foot x at the end [m]
    foot_height_end: np.ndarray   # [m]
    min_clearance: np.ndarray     # [m], nan where the foot was never in mid-swing
    min_clearance_t: np.ndarray
    min_clearance_x: np.ndarray
    min_clearance_q1: np.ndarray
    misalignment_max: np.ndarray  # [rad], nan without a target
    effort: np.ndarray            # [N^2 m^2 s]
    x_end: np.ndarray             # (R, 2n)
    peak_torque: np.ndarray       # (R, m) [N m]
    peak_velocity: np.ndarray     # (R, n) [rad/s]
    final_output: np.ndarray      # (R, k)
    scuffs: np.ndarray            # (R, w) scuff times, nan-padded


def batch_signature(phase: PhaseSimulator) -> tuple:
    """What phases must share to run in one :func:`run_phase_batch` call (module, guards, integrator, sizes)."""
    s = phase.settings
    cd_shape = tuple((np.asarray(a).dtype.str, np.asarray(a).ndim) for a in phase.cd)
    return (phase.mod.__name__, phase.gk.tobytes(), phase.gk.shape, s.integrator, s.max_points, phase.plant.p.size,
            tuple(phase.act), cd_shape)


def batch_blocks(R: int, T: int, smallest: int = 2):
    """A function that hands out the next block ``(lo, hi)`` of runs 0 .. R-1 to whichever of T threads calls it,
    and ``None`` when all are taken; safe to call from several threads at once.

    The blocks shrink as the runs run out (guided scheduling): each is the larger of ``smallest`` and the runs
    left over ``2 T``. So the threads take few blocks (each one a Python call into compiled code, some tens of
    microseconds), and they finish nearly together whatever each run costs. Dealing the runs in turn, thread w
    taking w, w + T, ..., had put every slow run on one thread where the costs alternate. A two-valued grid
    does that in the order ``underwalk sweep`` gives its points, gain fastest: ``gain=100,1000`` over dq1 ran
    at 0.17 s on two threads against 0.11 s for the same runs ordered by gain (docs/benchmarks.md).
    """
    import threading

    if R < 0 or T < 1 or smallest < 1:
        raise ParameterError(f"batch_blocks: R = {R}, T = {T}, smallest = {smallest}: need R >= 0, T >= 1, smallest >= 1")
    lock = threading.Lock()
    nxt = [0]

    def take():
        with lock:
            lo = nxt[0]
            if lo >= R:
                return None
            hi = min(R, lo + max(smallest, (R - lo) // (2 * T)))
            nxt[0] = hi
            return lo, hi
    return take


def run_phase_batch(phases, x0, t_max, *, t0: float = 0.0, strike_distance=0.05, target=None,
                    scuff_width: int = 8) -> BatchRun:
    """Run ``phases[r]`` from ``x0[r]`` to a stopping guard or ``t_max[r]``, all in one compiled call.

    The phases (each a :class:`PhaseSimulator`, any parameters, gains, constraints and guard
    offsets) must share :func:`batch_signature`; the runs go to as many threads as numba's thread count
    (one per core, ``NUMBA_NUM_THREADS`` or ``numba.set_num_threads``), each run exactly as
    :meth:`PhaseSimulator.run` would integrate it.

    Parameters
    ----------
    phases : sequence of PhaseSimulator (R,)
    x0 : array (R, 2n)
    t_max : float or array (R,) [s]
    strike_distance : float or array (R,) [m]
        The mid-swing window of the clearance metric.
    target : array (R, n) or None
        End postures for the misalignment metric (rows of nan: no target).
    """
    phases = list(phases)
    R = len(phases)
    if R == 0:
        raise ParameterError("run_phase_batch: no phases")
    sig = batch_signature(phases[0])
    checked = {id(phases[0])}            # runs share phases: each distinct one checked once
    for i, ph in enumerate(phases):
        if id(ph) in checked:
            continue
        checked.add(id(ph))
        if batch_signature(ph) != sig:
            raise ParameterError(f"run_phase_batch: phase {i} has another module, guard table or integrator than"
                                 " phase 0 (group the runs by batch_signature)")
    first = phases[0]
    M = first.mod                      # the column numbers BS_*, BI_*, BF_* are the template's
    n = first.plant.n
    x0 = np.ascontiguousarray(np.asarray(x0, dtype=np.float64).reshape(R, 2 * n))
    # runs share phases (a study varies the start of a few simulators): the per-phase rows are built once per
    # distinct phase and indexed by run
    slot: dict = {}
    uniq: list = []
    for ph in phases:
        if id(ph) not in slot:
            slot[id(ph)] = len(uniq)
            uniq.append(ph)
    which = np.fromiter((slot[id(ph)] for ph in phases), dtype=np.int64, count=R)
    S = np.empty((R, M.BS_SIZE))
    S[:, M.BS_T0] = t0
    S[:, M.BS_T_MAX] = np.broadcast_to(np.asarray(t_max, dtype=np.float64), (R,))
    if not np.all(np.isfinite(S[:, M.BS_T_MAX]) & (S[:, M.BS_T_MAX] > t0)):
        raise ParameterError(f"run_phase_batch: every t_max must be finite and > t0 = {t0!r}")
    S[:, M.BS_STRIKE_DISTANCE] = np.broadcast_to(np.asarray(strike_distance, dtype=np.float64), (R,))
    TGT = np.full((R, n), np.nan) if target is None else np.ascontiguousarray(np.asarray(target, dtype=np.float64))
    S[:, M.BS_HAS_TARGET] = np.all(np.isfinite(TGT), axis=1)
    cols = [M.BS_RTOL, M.BS_ATOL, M.BS_H_INIT, M.BS_H_MAX, M.BS_VMAX, M.BS_SING_TOL, M.BS_MIN_STEP]
    per = np.array([[st.rtol, st.atol, 0.0, st.max_step, st.max_velocity, st.singular_tol, st.min_step]
                    for st in (ph.settings for ph in uniq)], dtype=np.float64)
    S[:, cols] = per[which]
    PP = np.ascontiguousarray(np.stack([ph.plant.p for ph in uniq]).astype(np.float64, copy=False)[which])
    SAME = np.array([ph.same for ph in uniq], dtype=np.bool_)[which]
    C = np.ascontiguousarray(np.stack([ph.c for ph in uniq])[which])
    G = np.ascontiguousarray(np.stack([ph.ground for ph in uniq])[which])
    GP = np.ascontiguousarray(np.stack([ph.gp for ph in uniq])[which])
    # the controller data of each run (the list is built by the module's cached cd_list / cd_push: typed.List
    # from Python would compile its methods anew in every process). A controller whose hot path counts
    # references (not REFCOUNT_FREE) gets a copy per run: the threads would otherwise contend for the counts
    # of the same arrays on every evaluation. Without counts the runs of one phase share one copy (measured
    # alike, /work/perfscripts/cdshare.py).
    per_run = not getattr(M, "REFCOUNT_FREE", False)
    own = [tuple(np.array(a, copy=True) for a in ph.cd) for ph in uniq]
    CDS = M.cd_list(own[which[0]] if not per_run else tuple(np.array(a, copy=True) for a in own[which[0]]))
    for u in which[1:]:
        M.cd_push(CDS, tuple(np.array(a, copy=True) for a in own[u]) if per_run else own[u])
    m = first.act.size
    k = int(M.n_outputs(first.cd))
    OI = np.zeros((R, M.BI_SIZE), dtype=np.int64)
    OF = np.empty((R, M.BF_SIZE))
    XE = np.empty((R, 2 * n))
    PT = np.empty((R, m))
    PV = np.empty((R, n))
    FE = np.full((R, k), np.nan)
    SC = np.full((R, scuff_width), np.nan)
    simulate_batch = M.simulate_batch_dp5 if first.settings.integrator == "DP5" else M.simulate_batch_dop853
    from numba import get_num_threads

    from .compiled import announce_batch_compile

    announce_batch_compile(M, first.settings.integrator)
    # as many Python threads as numba's thread count (NUMBA_NUM_THREADS, numba.set_num_threads), each running
    # blocks of runs in the compiled simulate_batch, which releases the GIL. The runs differ in cost by 5x and
    # more (a gain of 1000 against 100) in any order a study gives them, so the threads take blocks as they
    # finish (batch_blocks). The first call compiles (numba's compiler lock makes the other threads wait for it).
    T = max(1, min(int(get_num_threads()), R))
    args = (x0, S, PP, SAME, first.act, CDS, C, G, first.gk, GP, TGT, first.settings.max_points, 64, _SCUFF,
            OI, OF, XE, PT, PV, FE, SC)
    if T == 1:
        simulate_batch(0, R, *args)
    else:
        from concurrent.futures import ThreadPoolExecutor

        take = batch_blocks(R, T)

        def work():
            for lo, hi in iter(take, None):
                simulate_batch(lo, hi, *args)

        with ThreadPoolExecutor(max_workers=T, thread_name_prefix="underwalk-batch") as pool:
            for done in [pool.submit(work) for _ in range(T)]:
                done.result()      # a failure in a thread is raised here
    codes = OI[:, M.BI_STATUS]
    return BatchRun(
        code=codes, status=[STATUS_CODES[int(c)] for c in codes], npts=OI[:, M.BI_NPTS], n_events=OI[:, M.BI_NEV],
        last_event=[EVENT_NAMES.get(int(e), "") for e in OI[:, M.BI_LAST_EVENT]], nfev=OI[:, M.BI_NFEV],
        accepted=OI[:, M.BI_ACCEPTED], rejected=OI[:, M.BI_REJECTED], t_end=OF[:, M.BF_T_END],
        step_length=OF[:, M.BF_STEP_LENGTH], foot_height_end=OF[:, M.BF_FOOT_HEIGHT_END],
        min_clearance=OF[:, M.BF_MIN_CLEARANCE], min_clearance_t=OF[:, M.BF_MIN_CLEARANCE_T],
        min_clearance_x=OF[:, M.BF_MIN_CLEARANCE_X], min_clearance_q1=OF[:, M.BF_MIN_CLEARANCE_Q1],
        misalignment_max=OF[:, M.BF_MISALIGNMENT_MAX],
        effort=OF[:, M.BF_EFFORT], x_end=XE, peak_torque=PT, peak_velocity=PV, final_output=FE, scuffs=SC)
