r"""The gait-design problem: impact-invariant Bezier constraints and their periodic orbit on the zero dynamics.

Parameterization (Westervelt, Grizzle, Koditschek, IEEE TAC 48(1), 2003, section V)
--------------------------------------------------------------------------------------
Every actuated coordinate follows a Bezier polynomial of degree ``M`` in the
normalized phase ``s = (theta - theta+) / (theta- - theta+)``, ``theta = c . q``::

    q_a = Phi_a(s) = sum_k A[a, k] C(M, k) s^k (1 - s)^(M - k),   q_u = (theta - c_a . q_a) / c_u.

The decision vector is ``x = (A[:, 2:M+1].ravel(), theta-)``. The end posture
``q- = q(theta-)`` and velocity direction ``q'(theta-)`` come from the last two
columns; the relabeled post-impact posture ``q+ = R(q-)`` gives
``theta+ = c . q+`` and ``A[:, 0] = (q+)_a``; the impact map (Hurmuzlu-Marghitu,
:func:`underwalk.model.contact.impact`) of the unit pre-impact rate gives
``dq+ = R(Delta(q-) q'(theta-))``, ``delta = c . dq+`` and
``A[:, 1] = A[:, 0] + (dq+)_a / delta (theta- - theta+) / M`` (impact
invariance; :func:`underwalk.analysis.hzd.impact_invariant_bezier` is the same
construction and the tests check they agree to round-off).

The orbit without simulation
----------------------------
The unactuated coordinate is cyclic in the kinetic energy (chain coordinates:
``q_u`` is the absolute stance angle), so ``sigma = D_u . dq = alpha dtheta``,
``alpha = D_u . q'``, obeys ``sigma dsigma/dtheta = -alpha gamma``,
``gamma = G_u`` (WGK 2003, eq. (42)-(46); :mod:`underwalk.analysis.hzd`)::

    zeta(theta) = sigma^2 / 2 = zeta+ - V(theta),   V(theta) = int_{theta+}^{theta} alpha gamma dtheta,

and the restricted Poincare map is ``zeta-_{k+1} = delta_zero^2 zeta-_k - V(theta-)``,
``delta_zero = delta alpha+ / alpha-``: fixed point
``zeta-* = -V(theta-) / (1 - delta_zero^2)``, stable iff ``delta_zero^2 < 1``,
existing iff ``zeta-* > 0`` and ``z(theta) = zeta(theta) / alpha^2 > 0`` on the step.
Along the orbit ``dtheta = sqrt(2 z)``, ``ddtheta = -(beta dtheta^2 + gamma) / alpha``,
``dq = q' dtheta``, ``ddq = q'' dtheta^2 + q' ddtheta``, the torques
``tau = B^-1 (D ddq + C dq + G)`` (actuated rows), the stance ground reaction
from Newton on the centre of mass (:func:`~underwalk.model.contact.ground_reaction_along`),
the step time ``T = int dtheta / dtheta_dot`` and the cost
``J = (1 / L) int |tau|^2 dt`` [N^2 m] (WGK 2003, eq. (73)); or (``objective="cot"``) the mechanical
cost of transport ``int sum_a |tau_a w_a| dt / (M g L)`` (``w = S dq``, the motors' speeds), ``|P|`` smoothed as
``sqrt(P^2 + (0.01 W)^2)``;
or (``objective="electrical"``, a :class:`Motor` per joint) the electrical cost of transport
``int sum_a max(0, P_a) dt / (M g L)`` of DC gear-motors, ``P_a = tau_a omega_a + R_a (tau_a / (G_a k_t,a))^2``
(the armature equation ``v = R i + k_e omega_m`` times ``i = tau / (G k_t)``, ``k_e = k_t`` in SI units, an
ideal gearbox ``omega_m = G omega``), ``max(0, P)`` smoothed as ``(P + sqrt(P^2 + (0.01 W)^2)) / 2``
(or the plain sum of ``P_a`` with ``Motor.regeneration``).

All integrals in ``theta`` are Clenshaw-Curtis on ``N + 1`` Chebyshev points of
``s`` (cumulative integration by the Chebyshev interpolant; spectral accuracy for
these analytic integrands), so every quantity is a smooth function of ``x`` and
finite differences of it are accurate to about ``1e-8`` relative: no adaptive
integrator inside the optimizer.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import chebyshev as npc

from ..errors import ParameterError

__all__ = ["Targets", "Limits", "Motor", "RobotSpec", "GaitProblem", "Orbit", "chebyshev_nodes", "OBJECTIVES",
           "POWER_SMOOTHING"]

#: the design objectives (``GaitProblem(objective=...)``, ``underwalk design --cost``)
OBJECTIVES = ("torque", "cot", "electrical")

#: [W] the smoothing power ``eps`` of ``|P| ~ sqrt(P^2 + eps^2)`` (cot) and ``max(0, P) ~ (P + sqrt(P^2 + eps^2)) / 2``
#: (electrical): it keeps the cost differentiable where a joint's power changes sign; the smoothed value exceeds the
#: exact one by at most ``eps`` (cot) or ``eps / 2`` (electrical) per joint at any instant
POWER_SMOOTHING = 0.01


@dataclass(frozen=True)
class Targets:
    """Design targets.

    Attributes
    ----------
    speed : float
        Average forward speed ``L / T`` [m/s], > 0.
    step_length : float or None
        Step length ``L`` (swing-foot position along the ground at the strike) [m]; None leaves it free.
    slope : float
        Ground slope [rad] (descending in +x).
    """

    speed: float
    step_length: float | None = None
    slope: float = 0.0


@dataclass(frozen=True)
class Limits:
    """Limits of the design, each a named constraint in every report.

    Attributes
    ----------
    max_torque : float
        Peak |torque| per joint [N m].
    mu : float
        Friction coefficient: ``|F_t| <= mu F_n`` in stance and at the impact.
    clearance : float
        Swing-foot height above the profile ``clearance * 4 s (1 - s)`` [m] (robots with knees).
    min_normal : float
        Normal ground force at least this fraction of the weight during stance (> 0: lift-off margin).
    knee_limit : float
        Knee hyperextension allowed [rad]: stance knee ``q3 <= knee_limit``, swing knee ``q4 >= -knee_limit``.
    max_map_slope, min_map_slope : float
        The restricted map's slope ``delta_zero^2`` in ``[min, max]`` (inside (0, 1): exponentially stable).
    min_phase_rate : float
        ``|dtheta/dt|`` at least this on the orbit [rad/s] (it gets over the top with a margin).
    min_decoupling : float
        ``|alpha(theta)|`` at least this fraction of its mean over the step (the decoupling term stays away from 0).
    strike_distance : float
        [m] as ``StopRule.strike_distance``: where the swing foot is this far ahead it must be above the ground.
    """

    max_torque: float = 50.0
    mu: float = 0.8
    clearance: float = 0.01
    min_normal: float = 0.05
    knee_limit: float = 0.0
    max_map_slope: float = 0.95
    min_map_slope: float = 1e-3
    min_phase_rate: float = 0.2
    min_decoupling: float = 0.1
    strike_distance: float = 0.05


def _motor_values(value, what: str, *, positive: bool) -> tuple:
    """``value`` (a number or a sequence of numbers) as a tuple of finite floats, ``> 0`` or ``>= 0``."""
    items = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if not items:
        raise ParameterError(f"{what} = {value!r}: give one value or one per actuated joint")
    out = []
    for i, v in enumerate(items):
        name = what if len(items) == 1 else f"{what}[{i}]"
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ParameterError(f"{name} = {v!r}: must be a number")
        f = float(v)
        if not math.isfinite(f) or (f <= 0.0 if positive else f < 0.0):
            raise ParameterError(f"{name} = {f!r}: must be finite and {'> 0' if positive else '>= 0'}")
        out.append(f)
    return tuple(out)


@dataclass(frozen=True)
class Motor:
    """DC gear-motors at the actuated joints, for the electrical cost (``objective="electrical"``).

    Each field is one value (every joint) or one per actuated joint, in the order of
    ``model.actuated_indices``; the values are checked and stored as tuples of floats.

    Attributes
    ----------
    resistance : float or sequence of float
        Winding (terminal) resistance ``R`` [ohm], >= 0 (0: an ideal motor, no copper losses).
    gear_ratio : float or sequence of float
        ``G`` (motor turns per joint turn), > 0.
    torque_constant : float or sequence of float
        ``k_t`` [N m / A] (= the back-EMF constant ``k_e`` [V s / rad] in SI units), > 0.
    regeneration : bool
        False (default): a joint whose electrical power is negative (braking) gives nothing back, the energy
        is dissipated in the drive (``max(0, P_a)`` per joint). True: negative power returns to a shared supply
        (``sum_a P_a``), so braking one joint pays for driving another.
    """

    resistance: tuple
    gear_ratio: tuple
    torque_constant: tuple
    regeneration: bool = False

    def __post_init__(self):
        object.__setattr__(self, "resistance", _motor_values(self.resistance, "motor resistance", positive=False))
        object.__setattr__(self, "gear_ratio", _motor_values(self.gear_ratio, "motor gear_ratio", positive=True))
        object.__setattr__(self, "torque_constant", _motor_values(self.torque_constant, "motor torque_constant",
                                                                  positive=True))
        if not isinstance(self.regeneration, (bool, np.bool_)):
            raise ParameterError(f"motor regeneration = {self.regeneration!r}: must be True or False")
        object.__setattr__(self, "regeneration", bool(self.regeneration))

    @classmethod
    def of(cls, value) -> Motor | None:
        """A Motor from a Motor, a mapping with the field names as keys, or None (no motor)."""
        if value is None or isinstance(value, cls):
            return value
        if not isinstance(value, dict):
            raise ParameterError(f"motor = {value!r}: a Motor or a dict with keys resistance, gear_ratio,"
                                 " torque_constant (and optionally regeneration)")
        fields = ("resistance", "gear_ratio", "torque_constant", "regeneration")
        unknown = [k for k in value if k not in fields]
        if unknown:
            raise ParameterError(f"motor: unknown key {unknown[0]!r}; the keys are {', '.join(fields)}")
        missing = [k for k in fields[:3] if k not in value]
        if missing:
            raise ParameterError(f"motor: {', '.join(missing)} missing; the motor model needs resistance [ohm],"
                                 " gear_ratio and torque_constant [N m / A]")
        return cls(**value)

    def per_joint(self, k: int, joints=()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(R, G, k_t)`` as (k,) arrays for ``k`` actuated joints (a single value is used for every joint)."""
        out = []
        for name, flag, v in (("resistance", "--motor-resistance", self.resistance),
                              ("gear_ratio", "--gear-ratio", self.gear_ratio),
                              ("torque_constant", "--torque-constant", self.torque_constant)):
            if len(v) not in (1, k):
                on = f" ({', '.join(joints)})" if joints else ""
                raise ParameterError(f"motor {name} ({flag}) has {len(v)} values; the robot has {k} actuated"
                                     f" joints{on}: give one value or {k}")
            out.append(np.full(k, v[0]) if len(v) == 1 else np.array(v, dtype=float))
        return out[0], out[1], out[2]


@dataclass(frozen=True)
class RobotSpec:
    """What the designer needs to know about a robot beyond its model.

    Attributes
    ----------
    name : str
        underwalk robot name (``underwalk.robots.get``), or the name a robot file gives its robot.
    c : tuple of float
        Default phase weights ``theta = c . q``.
    knees : tuple of (int, int) or ()
        ``(coordinate, sign)``: ``sign * q <= knee_limit`` is the no-hyperextension constraint.
    clearance : bool
        Whether a clearance profile applies (False for straight legs: a compass gait's swing foot
        must pass through the ground at mid-stance; only "no strike ahead" is imposed).
    coordinates : str
        The model's coordinates as a scenario names them (``chain``, ``thesis``, ``tree``).
    family : str
        The designer's family (:data:`underwalk.design.robot.FAMILIES`) whose reference start is used.
    perm : tuple of int
        ``perm[i]``: the model coordinate of the family's canonical coordinate ``i`` (empty: identity).
    source : str or None
        Absolute path of the robot file (None for a named robot).
    """

    name: str
    c: tuple
    knees: tuple = ()
    clearance: bool = True
    coordinates: str = "chain"
    builder: object = field(default=None, repr=False, compare=False)
    family: str = ""
    perm: tuple = ()
    source: str | None = None


#: the clearance constraint's grid is this many times finer than the optimization grid (the 4x check grid)
#: in mid-swing, the phase interval CLEARANCE_MID (see GaitProblem)
CLEARANCE_FACTOR = 4
CLEARANCE_MID = (0.1, 0.9)


def chebyshev_nodes(N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``s_j = (1 - cos(pi j / N)) / 2`` (N+1,), Clenshaw-Curtis weights on [0, 1] and the cumulative matrix.

    Returns ``(s, w, Q)``: ``sum w f ~ int_0^1 f ds`` and ``(Q f)_j ~ int_0^{s_j} f ds`` (exact for
    polynomials of degree <= N: interpolate in Chebyshev polynomials, integrate, evaluate). Computed once
    per ``N`` in a process (0.2 s at N = 128) and returned as fresh copies.
    """
    s, w, Q = _chebyshev_nodes(int(N))
    return s.copy(), w.copy(), Q.copy()


@functools.lru_cache(maxsize=16)
def _chebyshev_nodes(N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    j = np.arange(N + 1)
    x = -np.cos(np.pi * j / N)                # ascending in [-1, 1]
    s = 0.5 * (1.0 + x)
    V = npc.chebvander(x, N)                  # (N+1, N+1): values of T_k at the nodes
    Vinv = np.linalg.inv(V)
    Q = np.empty((N + 1, N + 1))
    for k in range(N + 1):
        ck = np.zeros(N + 1)
        ck[k] = 1.0
        Q[:, k] = npc.chebval(x, npc.chebint(ck, lbnd=-1.0)) * 0.5   # ds = dx / 2
    Q = Q @ Vinv
    w = Q[-1].copy()
    return s, w, Q


def _bernstein(s: np.ndarray, M: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bernstein basis and its first two s-derivatives at ``s`` (len(s), M+1)."""
    def basis(m):
        if m < 0:
            return np.zeros((s.size, 0))
        return np.stack([math.comb(m, k) * s ** k * (1 - s) ** (m - k) for k in range(m + 1)], axis=1)
    B0 = basis(M)
    D1 = np.zeros((M, M + 1))                 # forward differences: dPhi/ds = M sum (a_{k+1} - a_k) b_{k,M-1}
    for k in range(M):
        D1[k, k], D1[k, k + 1] = -M, M
    B1 = basis(M - 1) @ D1
    if M >= 2:
        D2 = np.zeros((M - 1, M))
        for k in range(M - 1):
            D2[k, k], D2[k, k + 1] = -(M - 1), M - 1
        B2 = basis(M - 2) @ D2 @ D1
    else:
        B2 = np.zeros_like(B0)
    return B0, B1, B2


@dataclass(eq=False)
class Orbit:
    """The periodic orbit of one design vector, on a grid of ``s`` (arrays are (N+1,) or (n, N+1)).

    ``ok`` is False when the orbit does not exist (no positive fixed point; then the rates are NaN).
    ``constraints`` maps each constraint name to its values (``>= 0`` holds; equalities ``== 0``).
    ``cost`` is J [N^2 m], ``cot`` the mechanical cost of transport, ``electrical`` the electrical cost of
    transport (NaN without a :class:`Motor`), ``objective`` the one the problem minimizes.
    """

    A: np.ndarray
    theta_plus: float
    theta_minus: float
    delta: float
    delta_zero2: float
    zeta_star: float
    s: np.ndarray
    theta: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    dtheta: np.ndarray
    alpha: np.ndarray
    V: np.ndarray
    tau: np.ndarray
    force: np.ndarray
    foot: np.ndarray
    height: np.ndarray
    impulse: np.ndarray
    lift_off: np.ndarray
    q_plus: np.ndarray
    dq_plus: np.ndarray
    step_length: float
    period: float
    speed: float
    cost: float
    ok: bool
    constraints: dict
    equalities: dict
    cot: float = math.nan
    objective: float = math.nan
    electrical: float = math.nan


class GaitProblem:
    """Evaluation of a design vector: the orbit, the cost and the named constraints.

    Parameters
    ----------
    model : Model
        The walker (one unactuated coordinate, cyclic in the kinetic energy).
    spec : RobotSpec
    targets : Targets
    limits : Limits
    degree : int
        Bezier degree ``M`` (3..12).
    c : array_like (n,), optional
        Phase weights (default ``spec.c``).
    nodes : int
        Chebyshev intervals ``N`` of the grid (8..2000).
    objective : str
        ``torque`` (J), ``cot`` (mechanical cost of transport) or ``electrical`` (needs ``motor``).
    motor : Motor or dict, optional
        DC gear-motors of the actuated joints; with it :attr:`Orbit.electrical` is computed whatever the objective.
    """

    def __init__(self, model, spec: RobotSpec, targets: Targets, limits: Limits, degree: int = 5, c=None,
                 nodes: int = 32, objective: str = "torque", motor: Motor | dict | None = None):
        if isinstance(degree, bool) or not isinstance(degree, int) or not 3 <= degree <= 12:
            raise ParameterError(f"degree = {degree!r}: an int in 3..12 (--degree)")
        if isinstance(nodes, bool) or not isinstance(nodes, int) or not 8 <= nodes <= 2000:
            raise ParameterError(f"nodes = {nodes!r}: an int in 8..2000")
        self.model, self.spec, self.targets, self.limits, self.M = model, spec, targets, limits, degree
        n = model.n
        self.act = list(model.actuated_indices)
        rest = [i for i in range(n) if i not in self.act]
        if len(rest) != 1:
            raise ParameterError(f"{model.name}: {len(rest)} unactuated coordinates; the designer needs one")
        self.u = rest[0]
        c = np.array(spec.c if c is None else c, dtype=float).reshape(-1)
        if c.shape != (n,) or not np.all(np.isfinite(c)) or c[self.u] == 0:
            raise ParameterError(f"phase weights c = {c.tolist()}: {n} finite weights, nonzero on coordinate {self.u}")
        self.c = c
        self.k = len(self.act)
        self.N = nodes
        self.s, self.w, self.Q = chebyshev_nodes(nodes)
        self.B0, self.B1, self.B2 = _bernstein(self.s, degree)
        # the swing foot's clearance is a function of the posture alone (kinematics of the Bezier curves):
        # it is imposed at the optimization grid's interior nodes and, in mid-swing (s in CLEARANCE_MID), at
        # the nodes of the 4x finer grid the design is checked on (CLEARANCE_FACTOR; they hold the coarser
        # grid's), so that the foot cannot dip under the profile between the nodes. Not near the ends: there
        # the Chebyshev nodes are already close (~2e-3 apart at 32 nodes), foot and profile both start from
        # zero, and many nearly equal rows there stall SLSQP's subproblem.
        sf = chebyshev_nodes(CLEARANCE_FACTOR * nodes)[0]
        keep = [j for j in range(1, sf.size - 1)
                if j % CLEARANCE_FACTOR == 0 or CLEARANCE_MID[0] <= sf[j] <= CLEARANCE_MID[1]]
        self.s_clear = sf[keep]
        self.B0_clear = _bernstein(self.s_clear, degree)[0]
        self.Bact = np.asarray(model.input_matrix(), dtype=float)[self.act]
        p = model.p
        self.weight = float(np.sum(p[n:2 * n]) * p[4 * n])
        self.nx = self.k * (degree - 1) + 1
        if objective not in OBJECTIVES:
            raise ParameterError(f"objective = {objective!r}: 'torque' (J = int |tau|^2 dt / L), 'cot'"
                                 " (mechanical cost of transport) or 'electrical' (electrical cost of transport)")
        self.objective = objective
        self.motor = Motor.of(motor)
        if objective == "electrical" and self.motor is None:
            raise ParameterError("objective = 'electrical' needs a motor: motor=Motor(resistance=R, gear_ratio=G,"
                                 " torque_constant=KT) (CLI: --motor-resistance, --gear-ratio, --torque-constant)")
        self.B = np.asarray(model.input_matrix(), dtype=float)
        self.motor_map = model.has_motor_map
        self._motor = None if self.motor is None else \
            self.motor.per_joint(self.k, tuple(model.coords.names[j] for j in self.act))

    # ------------------------------------------------------------------ parameterization

    def unpack(self, x) -> tuple[np.ndarray, float]:
        """``(A_free (k, M-1), theta-)`` of a design vector."""
        x = np.asarray(x, dtype=float)
        return x[:-1].reshape(self.k, self.M - 1), float(x[-1])

    def pack(self, A, theta_minus: float) -> np.ndarray:
        """Design vector from the full coefficients ``A`` (k, M+1) (columns 0, 1 are dropped)."""
        return np.r_[np.asarray(A, float)[:, 2:].ravel(), float(theta_minus)]

    def complete(self, x):
        """Full coefficients ``A`` (k, M+1) with the impact-invariant columns 0, 1, and the impact data.

        Returns ``(A, theta+, theta-, q-, d1-, q+, dq+ per unit rate, delta, ImpactResult)``.
        """
        from ..model.contact import impact, relabel

        Af, th_m = self.unpack(x)
        m, c, act, u, M = self.model, self.c, self.act, self.u, self.M
        n = m.n
        A = np.empty((self.k, M + 1))
        A[:, 2:] = Af
        q_m = np.empty(n)
        q_m[act] = A[:, M]
        q_m[u] = (th_m - c[act] @ A[:, M]) / c[u]
        q_p = relabel(m, q_m)
        th_p = float(c @ q_p)
        if th_p == th_m:
            raise ParameterError(f"theta+ = theta- = {th_m!r}: the step has no length in theta")
        d1 = np.empty(n)
        d1[act] = M * (A[:, M] - A[:, M - 1]) / (th_m - th_p)
        d1[u] = (1.0 - c[act] @ d1[act]) / c[u]
        res = impact(m, q_m, d1, slope=self.targets.slope)
        _, dq_p = relabel(m, q_m, res.dq)
        delta = float(c @ dq_p)
        A[:, 0] = q_p[act]
        A[:, 1] = A[:, 0] + (dq_p[act] / delta if delta != 0 else 0.0) * (th_m - th_p) / M
        return A, th_p, th_m, q_m, d1, q_p, dq_p, delta, res

    # ------------------------------------------------------------------ the orbit

    def orbit(self, x, B=None) -> Orbit:
        """The periodic orbit of ``x`` and every named constraint on the grid (see the module docstring)."""
        from ..model.contact import ground_reaction_along

        m, c, act, u, lim, tg = self.model, self.c, self.act, self.u, self.limits, self.targets
        B0, B1, B2 = (self.B0, self.B1, self.B2) if B is None else B[:3]
        s, w, Q = (self.s, self.w, self.Q) if B is None else B[3:6]
        A, th_p, th_m, q_m, d1_m, q_p, dq_p, delta, res = self.complete(x)
        n = m.n
        Dth = th_m - th_p
        theta = th_p + s * Dth
        P = A @ B0.T                               # (k, N+1)
        P1 = A @ B1.T / Dth
        P2 = A @ B2.T / Dth ** 2
        q = np.empty((n, s.size))
        q1 = np.empty_like(q)
        q2 = np.empty_like(q)
        q[act], q1[act], q2[act] = P, P1, P2
        ca = c[act]
        q[u] = (theta - ca @ P) / c[u]
        q1[u] = (1.0 - ca @ P1) / c[u]
        q2[u] = -(ca @ P2) / c[u]
        alpha = np.empty(s.size)
        beta = np.empty(s.size)
        gamma = np.empty(s.size)
        Ds = []
        kern, par = m.kernels, np.ascontiguousarray(m.p)    # the compiled kernels, called without re-checking
        qT, q1T = np.ascontiguousarray(q.T), np.ascontiguousarray(q1.T)
        for j in range(s.size):
            D = kern.mass_matrix(qT[j], par)
            Gu = float(kern.gravity_vector(qT[j], par)[u])
            Ds.append(D)
            alpha[j] = D[u] @ q1T[j]
            beta[j] = D[u] @ q2[:, j] + float(kern.bias(qT[j], q1T[j], par)[u]) - Gu
            gamma[j] = Gu
        V = Dth * (Q @ (alpha * gamma))            # V(theta) = int_{theta+}^{theta} alpha gamma dtheta
        a_p, a_m = alpha[0], alpha[-1]
        dz2 = (delta * a_p / a_m) ** 2             # delta_zero^2, the restricted map's slope
        zeta_star = -V[-1] / (1.0 - dz2) if dz2 != 1.0 else -math.inf
        zeta = dz2 * zeta_star - V                 # zeta+ = delta_zero^2 zeta-*
        z = zeta / alpha ** 2
        ok = bool(zeta_star > 0 and np.all(z > 0))
        sgn = 1.0 if Dth > 0 else -1.0
        zz = np.maximum(z, 1e-12)
        dth = sgn * np.sqrt(2.0 * zz)
        ddth = -(beta * dth ** 2 + gamma) / alpha
        dq = q1 * dth
        ddq = q2 * dth ** 2 + q1 * ddth
        gen = np.empty((n, s.size))
        dqT = np.ascontiguousarray(dq.T)
        for j in range(s.size):
            gen[:, j] = Ds[j] @ ddq[:, j] + kern.bias(qT[j], dqT[j], par)
        tau = np.linalg.solve(self.Bact, gen[act]) if self.Bact.shape[0] == self.Bact.shape[1] \
            else np.linalg.lstsq(self.Bact, gen[act], rcond=None)[0]
        force = ground_reaction_along(m, q, dq, ddq, tg.slope)
        cg, sg = math.cos(tg.slope), math.sin(tg.slope)
        foot = np.empty((2, s.size))
        kern.foot_path_into(qT, par, foot)
        ahead = foot[0] * cg - foot[1] * sg
        height = foot[1] * cg + foot[0] * sg
        dtds = np.abs(Dth) / np.sqrt(2.0 * zz)     # dt/ds
        T = float(w @ dtds)
        L = float(ahead[-1])
        speed = L / T if T > 0 else 0.0
        cost = float(w @ (np.sum(tau ** 2, axis=0) * dtds)) / L if L > 0 else math.inf
        # mechanical cost of transport int sum |tau_a w_a| dt / (M g L), |P| smoothed as sqrt(P^2 + (0.01 W)^2)
        power = tau * (self.B.T @ dq if self.motor_map else dq[act])     # motor torque times motor speed
        cot = float(w @ (np.sum(np.sqrt(power ** 2 + 1e-4), axis=0) * dtds)) / (self.weight * L) if L > 0 \
            else math.inf
        elec = self.electrical_cost(tau, dq, dtds, w, L) if self._motor is not None else math.nan
        rate_m = dth[-1]
        imp = res.impulse * rate_m                 # impulse and lift-off scale with the pre-impact rate
        lift = res.lift_off_velocity_ground * rate_m
        W = self.weight
        Fn, Ft = force[1], force[0]
        cons = {}
        cons["fixed_point"] = np.array([zeta_star / max(abs(a_m) ** 2, 1e-12)])
        cons["map_slope_min"] = np.array([dz2 - lim.min_map_slope])
        cons["map_slope_max"] = np.array([lim.max_map_slope - dz2])
        cons["phase_rate"] = (z - 0.5 * lim.min_phase_rate ** 2) / max(0.5 * lim.min_phase_rate ** 2, 1e-6)
        am = np.mean(np.abs(alpha))
        cons["decoupling"] = np.sign(a_p) * alpha / am - lim.min_decoupling
        cons["torque"] = np.concatenate([(lim.max_torque - tau).ravel(), (lim.max_torque + tau).ravel()]) \
            / lim.max_torque
        cons["normal_force"] = Fn / W - lim.min_normal
        cons["friction"] = np.concatenate([lim.mu * Fn - Ft, lim.mu * Fn + Ft]) / W
        # linear in the pre-impact rate: their signs are judged per unit rate (defined even where no orbit exists)
        imp1 = res.impulse * sgn
        cons["impact_normal"] = np.array([imp1[1]]) / (W * 0.01)
        cons["impact_friction"] = np.array([lim.mu * imp1[1] - imp1[0], lim.mu * imp1[1] + imp1[0]]) / (W * 0.01)
        cons["lift_off"] = np.array([res.lift_off_velocity_ground[1] * sgn]) / 0.1
        fv1 = m.foot_velocity(q_m, d1_m * sgn)
        cons["strike_descending"] = np.array([-(fv1[1] * cg + fv1[0] * sg)]) / 0.1
        inner = slice(1, s.size - 1)
        if self.spec.clearance:
            if B is None:          # on the finer clearance grid (its postures from the Bezier curves)
                sc = self.s_clear
                Pc = A @ self.B0_clear.T
                qc = np.empty((n, sc.size))
                qc[act] = Pc
                qc[u] = (th_p + sc * Dth - ca @ Pc) / c[u]
                fc = np.empty((2, sc.size))
                kern.foot_path_into(np.ascontiguousarray(qc.T), par, fc)
                hc = fc[1] * cg + fc[0] * sg
            else:                  # a given (finer) grid: its own interior nodes
                sc, hc = s[inner], height[inner]
            cons["clearance"] = (hc - lim.clearance * 4.0 * sc * (1.0 - sc)) / 0.01
        else:
            # straight legs: the foot must be above the ground wherever it is ahead of the strike distance
            # (C1 gate: (0.8 d - ahead)_+^2 / 0.001 lifts the constraint where the foot is behind; it is zero
            # from 0.8 d on, so between grid points the foot cannot dip under the ground at d)
            gate = np.maximum(0.8 * lim.strike_distance - ahead[inner], 0.0) ** 2 / 1e-3
            cons["no_early_strike"] = (height[inner] + gate) / 0.01
        for j, sign in self.spec.knees:
            # on the Bezier coefficients: the curve lies in their convex hull, so this holds for every s
            cons[f"knee_{m.coords.names[j]}"] = (lim.knee_limit - sign * A[act.index(j)]) / 0.05
        if tg.step_length is None:
            cons["step_length_min"] = np.array([(L - 2 * lim.strike_distance) / 0.1])
        eqs = {"strike": np.array([height[-1] / 0.01]), "speed": np.array([(speed - tg.speed) / 0.05])}
        if tg.step_length is not None:
            eqs["step_length"] = np.array([(L - tg.step_length) / 0.05])
        return Orbit(A, th_p, th_m, delta, float(dz2), float(zeta_star), s, theta, q, dq, ddq, dth, alpha, V, tau,
                     force, foot, height, imp, lift, q_p, dq_p * rate_m, L, T, speed, cost, ok, cons, eqs,
                     cot, {"torque": cost, "cot": cot, "electrical": elec}[self.objective], elec)

    def electrical_power(self, tau, dq, *, smooth: bool = True) -> np.ndarray:
        """Electrical power drawn by each joint's motor [W], (k, npts), with this problem's :class:`Motor`.

        ``P_a = tau_a omega_a + R_a (tau_a / (G_a k_t,a))^2``, ``omega = B^T dq`` (the joint rate conjugate to
        ``tau``). Without regeneration the drawn power is ``max(0, P_a)``, smoothed (``smooth``) as
        ``(P + sqrt(P^2 + eps^2)) / 2`` with ``eps = POWER_SMOOTHING`` W; with regeneration ``P_a`` itself.
        """
        if self._motor is None:
            raise ParameterError("no motor: GaitProblem(..., motor=Motor(...)) for the electrical power")
        R, G, kt = self._motor
        tau = np.asarray(tau, dtype=float)
        omega = self.B.T @ np.asarray(dq, dtype=float)
        cur = tau / (G * kt)[:, None]                                  # motor current [A]
        P = tau * omega + R[:, None] * cur ** 2
        if self.motor.regeneration:
            return P
        if smooth:
            return 0.5 * (P + np.sqrt(P ** 2 + POWER_SMOOTHING ** 2))
        return np.maximum(P, 0.0)

    def electrical_cost(self, tau, dq, dtds, w, L: float) -> float:
        """``int sum_a P_a dt / (M g L)`` (:meth:`electrical_power`, smoothed) by the quadrature weights ``w``."""
        if not L > 0:
            return math.inf
        return float(w @ (np.sum(self.electrical_power(tau, dq), axis=0) * dtds)) / (self.weight * L)

    def dense(self, nodes: int) -> tuple:
        """Bases for :meth:`orbit` on a finer Chebyshev grid (``orbit(x, problem.dense(257))``)."""
        s, w, Q = chebyshev_nodes(nodes)
        return _bernstein(s, self.M) + (s, w, Q)
