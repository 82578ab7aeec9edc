r"""Contact with the ground: rigid impact, relabeling, stance ground reaction.

Pure numpy on top of a :class:`~underwalk.model.dynamics.Model`; the geometry
is recomputed here from the chain parameters (conventions:
:mod:`underwalk.model.chain`), so these functions also serve as an
independent check of the compiled kernels.

Trees (a link hanging from the distal end of any earlier link, e.g. a torso
on the hip): the same formulas with the ancestor table ``T`` (``phi = T
theta``) in place of the prefix sums: ``r_ci = sum_k w_ik e_k`` with ``w_ik =
l_k`` for k a strict ancestor of i and ``c_i`` for k = i, so ``d r_ci / d
theta_j = sum_k w_ik T_kj t_k``; the swing foot is the distal end of link
``params.swing``. :func:`relabel` swaps two symmetric leg branches and leaves
the links on the hip (the torso) where they are (:func:`walker_legs`).

Extended coordinates
--------------------
``q_e = (q, p_x, p_y)``: the robot coordinates followed by the world position
``p`` of the stance foot (the chain's pivot). The centre of mass of link ``i``
is ``p + r_ci(theta)``, ``r_ci = sum_{k<i} l_k e_k + c_i e_i`` with
``e_k = (sin phi_k, cos phi_k)``, ``phi_k = theta_1 + ... + theta_k``. Its
Jacobian in chain coordinates is::

    d r_ci / d theta_j = sum_{k=j}^{i-1} l_k t_k + c_i t_i    (j <= i, else 0),
    t_k = d e_k / d phi_k = (cos phi_k, -sin phi_k).

The kinetic energy ``K = 1/2 dq_e^T D_e(q) dq_e`` has the Hessian::

    D_e = [ D(q)               sum_i m_i J_ci^T ]
          [ sum_i m_i J_ci     M I_2            ],   M = sum_i m_i,

with ``D = sum_i (m_i J_ci^T J_ci + I_i a_i a_i^T)``, ``a_i = d phi_i / dq``.

Ground frame
------------
The ground is a straight line through the stance foot descending by the slope
angle ``gamma`` in the walking direction ``+x``. Ground-frame components of a
world vector ``(v_x, v_y)`` are obtained by rotating it by ``+gamma``
(counter-clockwise)::

    tangential = v_x cos gamma - v_y sin gamma   (along the ground, downhill = +x side positive)
    normal     = v_x sin gamma + v_y cos gamma   (out of the ground, up positive)

``gamma = 0`` is flat ground: ``(tangential, normal) = (v_x, v_y)``.

References
----------
Y. Hurmuzlu, D. B. Marghitu, "Rigid body collisions of planar kinematic chains
with multiple contact points", The International Journal of Robotics Research
13(1), 1994.
J. W. Grizzle, G. Abba, F. Plestan, "Asymptotically stable walking for biped
robots: analysis via systems with impulse effects", IEEE Transactions on
Automatic Control 46(1), 2001 (the impact model in extended coordinates and the
coordinate relabeling).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from .._validate import finite_float
from ..errors import ParameterError
from .dynamics import Model, _vec

__all__ = [
    "ImpactResult",
    "extended_mass_matrix",
    "com_jacobians",
    "impact",
    "relabel",
    "is_symmetric",
    "ground_reaction",
    "ground_reaction_multiplier",
    "swing_foot_height",
    "to_ground_frame",
    "walker_legs",
    "ground_reaction_along",
]


# ----------------------------------------------------------------------------- helpers

_SYM_RTOL = 1e-9     # relative tolerance of the symmetry test (parameters read from files to ~10 digits)


def _slope(slope) -> float:
    if type(slope) is float and -1.5 < slope < 1.5:    # the common case, checked cheaply (NaN fails the test)
        return slope
    g = finite_float(slope, "slope")
    if not (-0.5 * math.pi < g < 0.5 * math.pi):
        raise ParameterError(f"slope = {g!r} rad: must lie in (-pi/2, pi/2)")
    return g


def to_ground_frame(v, slope: float = 0.0) -> np.ndarray:
    """World vector(s) ``(x, y)`` -> ground-frame ``(tangential, normal)``.

    Parameters
    ----------
    v : array_like, shape (2,) or (2, k)
        World components (any unit).
    slope : float
        Ground slope ``gamma`` [rad]; the ground descends by ``gamma`` in ``+x``.

    Returns
    -------
    ndarray, same shape as ``v``
        ``(v_x cos gamma - v_y sin gamma, v_x sin gamma + v_y cos gamma)``.
    """
    g = _slope(slope)
    v = np.asarray(v, dtype=float)
    if v.shape[:1] != (2,):
        raise ParameterError(f"v must have 2 rows (x, y), got shape {v.shape}")
    c, s = math.cos(g), math.sin(g)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _check_model(model) -> Model:
    if not isinstance(model, Model):
        raise ParameterError(f"model = {model!r}: must be an underwalk Model")
    return model


def _unpack(model: Model):
    _check_model(model)
    n = model.n
    p = model.p
    return n, p[:n], p[n:2 * n], p[2 * n:3 * n], p[3 * n:4 * n], float(p[4 * n])


def _geometry(model: Model, q: np.ndarray):
    """Chain-coordinate geometry at ``q`` (robot coordinates, already checked).

    Returns ``(theta, e, t, S, Jc, Jfoot)`` with ``e, t`` (n, 2) the link
    directions and their derivatives, ``S`` (n+1, 2) the prefix sums
    ``S[i] = sum_{k<i} l_k t_k``, ``Jc`` (n, n, 2) ``[link i, chain coordinate
    j, xy]`` the COM Jacobians and ``Jfoot`` (n, 2) ``[j, xy]`` the free end's.
    """
    n, L, _m, c, _I, _g = _unpack(model)
    theta = model.coords.to_chain(q)
    if not model.params.is_chain:
        return _tree_geometry(model, theta)
    phi = np.cumsum(theta)
    s, co = np.sin(phi), np.cos(phi)
    e = np.stack((s, co), axis=1)
    t = np.stack((co, -s), axis=1)
    S = np.zeros((n + 1, 2))
    np.cumsum(L[:, None] * t, axis=0, out=S[1:])
    tri = _tri(n)
    Jc = (S[:n, None, :] - S[None, :n, :] + (c[:, None] * t)[:, None, :]) * tri[:, :, None]
    Jfoot = S[n][None, :] - S[:n]
    return theta, e, t, S, Jc, Jfoot


def _tree_tables(params):
    """``(T, w, f)`` of a tree: ancestor table, COM weights and swing-foot weights, link order.

    ``T[i, j] = 1`` if link j is link i or an ancestor (``phi = T theta``);
    ``w[i, k] = l_k`` for k a strict ancestor of i, ``c_i`` for k = i (``r_ci =
    sum_k w[i, k] e_k``); ``f[k] = l_k`` for k on the path to the swing foot
    (``r_foot = sum_k f_k e_k``).
    """
    n = params.n
    T = params.ancestor_table()
    L = np.array([lk.length for lk in params.links])
    c = np.array([lk.com for lk in params.links])
    w = (T - np.eye(n)) * L[None, :] + np.diag(c)
    f = np.zeros(n)
    f[list(params.path())] = L[list(params.path())]
    return T, w, f


def _tree_geometry(model: Model, theta: np.ndarray):
    """:func:`_geometry` of a tree: ``d r_ci / d theta_j = sum_k w[i, k] T[k, j] t_k``.

    ``S`` (n+1, 2) holds the points as :meth:`Model.joint_positions` orders
    them, with ``t`` in place of ``e`` (row 0 the stance foot, row i+1 the
    distal end of link i).
    """
    params = model.params
    n = params.n
    T, w, f = _tree_tables(params)
    phi = T @ theta
    s, co = np.sin(phi), np.cos(phi)
    e = np.stack((s, co), axis=1)
    t = np.stack((co, -s), axis=1)
    S = np.zeros((n + 1, 2))
    L = np.array([lk.length for lk in params.links])
    for i in range(n):
        S[i + 1] = S[params.parents[i] + 1] + L[i] * t[i]
    Jc = np.einsum("ik,kj,kx->ijx", w, T, t)
    Jfoot = np.einsum("k,kj,kx->jx", f, T, t)
    return theta, e, t, S, Jc, Jfoot


_TRI: dict[int, np.ndarray] = {}


def _tri(n: int) -> np.ndarray:
    """Lower-triangular ones ``tri[i, j] = (j <= i)``: ``a_i = tri[i]`` is d phi_i / d theta."""
    T = _TRI.get(n)
    if T is None:
        T = np.tril(np.ones((n, n)))
        T.flags.writeable = False
        _TRI[n] = T
    return T


def _order(model: Model) -> np.ndarray:
    return np.asarray(model.coords.order, dtype=np.intp)


class _Coefficients:
    """Constant coefficient tensors of one model (built once, from the chain formulas).

    With ``r_ci = sum_k w_ik e_k`` (``w_ik = l_k`` for ``k < i``, ``c_i`` for
    ``k = i``) every Jacobian entry is a fixed combination of the ``t_k``::

        J_ci[:, a] = sum_k W[i, a, k] t_k,   W[i, a, k] = w_ik [order[a] <= k]

    so ``D[a, b] = sum_{k,l} Q[a, b, k, l] cos(phi_k - phi_l) + R[a, b]`` with
    ``Q = sum_i m_i W[i, a, k] W[i, b, l]`` and the rotational part
    ``R = sum_i I_i a_i a_i^T`` constant; the cross block and the swing-foot
    Jacobian are ``Wm @ t`` and ``F @ t``. Evaluating them is a handful of
    numpy calls, which is what makes :func:`impact` fast.
    """

    def __init__(self, model: Model):
        n, L, m, c, I, _g = _unpack(model)
        self.p = model.p
        self.params = model.params
        order = np.asarray(model.coords.order, dtype=np.intp)
        self.n = n
        self.inverse = np.asarray(model.coords.inverse, dtype=np.intp)
        chain = model.params.is_chain
        #: ancestor table of a tree (phi = T theta); None for a chain (phi = cumsum theta)
        self.T = None
        if chain:
            W = np.zeros((n, n, n))
            for i in range(n):
                for a in range(n):
                    j = order[a]
                    for k in range(j, i):
                        W[i, a, k] = L[k]
                    if j <= i:
                        W[i, a, i] = c[i]
            tri = _tri(n)[:, order]                          # [i, a] = d phi_i / d q_a
            F = L[None, :] * (np.arange(n)[None, :] >= order[:, None])
        else:
            # J_ci[:, a] = sum_k w[i, k] T[k, order[a]] t_k; the swing foot's with f_k T[k, order[a]]
            T, w, f = _tree_tables(model.params)
            self.T = T
            W = w[:, None, :] * T[:, order].T[None, :, :]
            tri = T[:, order]
            F = f[None, :] * T[:, order].T
        self.Q = np.einsum("i,iak,ibl->abkl", m, W, W).reshape(n * n, n * n)
        self.R = (tri.T * I) @ tri
        Wm = np.tensordot(m, W, axes=1)                      # (n, n) [a, k]
        Z = np.zeros((n, n))
        # rows (cross_x, cross_y, foot_x, foot_y) = G @ (cos phi, sin phi); t_k = (cos phi_k, -sin phi_k)
        self.G = np.block([[Wm, Z], [Z, -Wm], [F, Z], [Z, -F]])
        # M a_G = sum_k omega_k d^2 e_k/dt^2: omega_k = m_k c_k + l_k (mass hanging from link k's distal end)
        if chain:
            self.omega = m * c + L * (m.sum() - np.cumsum(m))
        else:
            self.omega = m * c + L * ((self.T - np.eye(n)).T @ m)
        self.weight = float(m.sum() * _g)
        self.asymmetry = _asymmetry(model, _SYM_RTOL)
        K0 = np.zeros((n + 4, n + 4))
        K0[n:n + 2, n:n + 2] = m.sum() * np.eye(2)
        K0[n:n + 2, n + 2:] = np.eye(2)
        K0[n + 2:, n:n + 2] = np.eye(2)
        self.K0 = K0
        for arr in (self.Q, self.R, self.G, self.K0, self.omega):
            arr.flags.writeable = False


_COEFFS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _coefficients(model: Model) -> _Coefficients:
    _check_model(model)
    co = _COEFFS.get(model)
    if co is None or co.p is not model.p or co.params is not model.params:
        co = _Coefficients(model)
        _COEFFS[model] = co
    return co


def _kkt(model: Model, q: np.ndarray) -> np.ndarray:
    """The symmetric impact matrix ``[[D_e, E^T], [E, 0]]``, (n+4, n+4), robot coordinates."""
    co = _coefficients(model)
    n = co.n
    phi = np.cumsum(q[co.inverse]) if co.T is None else co.T @ q[co.inverse]
    D = (co.Q @ np.cos(np.subtract.outer(phi, phi)).ravel()).reshape(n, n)
    rows = (co.G @ np.concatenate((np.cos(phi), np.sin(phi)))).reshape(4, n)
    K = co.K0.copy()
    K[:n, :n] = D + co.R
    K[n:, :n] = rows
    K[:n, n:] = rows.T
    return K


def _extended(model: Model, q: np.ndarray):
    """``(D_e, E)`` in robot coordinates, E the swing-foot Jacobian (2, n+2)."""
    K = _kkt(model, q)
    n = model.n
    return K[:n + 2, :n + 2].copy(), K[n + 2:, :n + 2].copy()


# ----------------------------------------------------------------------------- public API


def com_jacobians(model: Model, q) -> np.ndarray:
    """Jacobians of the links' centres of mass w.r.t. the robot coordinates.

    Parameters
    ----------
    model : Model
    q : array_like, shape (n,)
        Robot coordinates [rad].

    Returns
    -------
    ndarray, shape (n, 2, n)
        ``J[i]`` = d(COM of link i, chain order)/dq, a (2, n) matrix [m]
        (module docstring).
    """
    _check_model(model)
    q = _vec(q, model.n, "q")
    _theta, _e, _t, _S, Jc, _Jf = _geometry(model, q)
    return Jc[:, _order(model), :].transpose(0, 2, 1).copy()


def extended_mass_matrix(model: Model, q) -> np.ndarray:
    """Kinetic-energy Hessian ``D_e(q)`` in the extended coordinates ``(q, p_x, p_y)``.

    Parameters
    ----------
    model : Model
        Any planar chain; ``p`` is the world position of its pivot (the stance foot).
    q : array_like, shape (n,)
        Robot coordinates [rad].

    Returns
    -------
    ndarray, shape (n+2, n+2)
        Symmetric positive definite [kg m^2, kg m, kg]; the top-left ``n x n``
        block is the model's ``D(q)``, the bottom-right block ``M I_2`` with
        ``M`` the total mass (module docstring; Grizzle et al. 2001).
    """
    _check_model(model)
    q = _vec(q, model.n, "q")
    return _extended(model, q)[0]


@dataclass(frozen=True)
class ImpactResult:
    """Outcome of a rigid plastic impact of the swing foot (see :func:`impact`).

    Attributes
    ----------
    dq : ndarray, shape (n,)
        Post-impact joint velocities, robot coordinates, *before* relabeling [rad/s].
    dq_e : ndarray, shape (n+2,)
        Post-impact extended velocities ``(dq, dp_x, dp_y)``.
    impulse : ndarray, shape (2,)
        Impulse of the ground on the robot at the impacting (new stance) foot,
        ground frame ``(tangential, normal)`` [N s] (module docstring).
    impulse_world : ndarray, shape (2,)
        The same impulse in world components ``(x, y)`` [N s].
    lift_off_velocity : ndarray, shape (2,)
        World velocity ``(x, y)`` of the old stance foot just after impact [m/s].
    lift_off_velocity_ground : ndarray, shape (2,)
        The same in the ground frame ``(tangential, normal)`` [m/s]; the old
        stance foot leaves the ground iff the normal component is > 0.
    energy_loss : float
        Kinetic energy before minus after [J]: ``1/2 d^T D_e d >= 0`` with
        ``d = dq_e- - dq_e+``, evaluated as ``-1/2 F . v_foot-`` (the impulse
        times the pre-impact swing-foot velocity; equal by the impact equations).
    slope : float
        The slope used for the ground-frame components [rad].
    """

    dq: np.ndarray
    dq_e: np.ndarray
    impulse: np.ndarray
    impulse_world: np.ndarray
    lift_off_velocity: np.ndarray
    lift_off_velocity_ground: np.ndarray
    energy_loss: float
    slope: float = 0.0


def impact(model: Model, q, dq, *, slope: float = 0.0) -> ImpactResult:
    r"""Rigid plastic impact of the swing foot (the chain's free end) with the ground.

    Solves the impact equations of Hurmuzlu & Marghitu (1994) in the form of
    Grizzle, Abba & Plestan (2001) in one linear solve::

        [ D_e(q)  -E(q)^T ] [ dq_e+ ]   [ D_e(q) dq_e- ]
        [ E(q)     0      ] [ F     ] = [ 0            ],   dq_e- = (dq-, 0, 0),

    ``E = d(swing-foot world position)/d q_e`` (2, n+2). Assumptions: the
    impact is instantaneous, the impacting foot neither slips nor rebounds,
    the old stance foot leaves the ground without interaction (check
    ``lift_off_velocity_ground[1] > 0``) and the actuators are not impulsive.

    Parameters
    ----------
    model : Model
        The walker, pivot = stance foot, free end = swing foot.
    q : array_like, shape (n,)
        Configuration at impact, robot coordinates [rad].
    dq : array_like, shape (n,)
        Pre-impact velocities [rad/s].
    slope : float, keyword-only
        Ground slope [rad] for the ground-frame components only (the impact
        itself does not depend on it).

    Returns
    -------
    ImpactResult
    """
    _check_model(model)
    n = model.n
    q = _vec(q, n, "q")
    dq = _vec(dq, n, "dq")
    g = _slope(slope)
    # symmetric form: [[D_e, E^T], [E, 0]] (dq_e+, -F) = (D_e dq_e-, 0)
    K = _kkt(model, q)
    rhs = K[:, :n] @ dq
    ux, uy = float(rhs[n + 2]), float(rhs[n + 3])      # swing-foot velocity before impact, E dq_e-
    rhs[n + 2:] = 0.0
    x = np.linalg.solve(K, rhs)
    dqe = x[:n + 2]
    fx, fy = -float(x[n + 2]), -float(x[n + 3])
    # K- - K+ = 1/2 d^T D_e d with d = dq_e- - dq_e+, D_e d = -E^T F, E dq_e+ = 0:  = -1/2 F . (E dq_e-)
    loss = -0.5 * (fx * ux + fy * uy)
    c, s = math.cos(g), math.sin(g)
    vx, vy = float(dqe[n]), float(dqe[n + 1])
    return ImpactResult(dq=dqe[:n].copy(), dq_e=dqe, impulse=np.array([c * fx - s * fy, s * fx + c * fy]),
                        impulse_world=np.array([fx, fy]), lift_off_velocity=np.array([vx, vy]),
                        lift_off_velocity_ground=np.array([c * vx - s * vy, s * vx + c * vy]),
                        energy_loss=loss, slope=g)


def is_symmetric(model: Model, rtol: float = 1e-9) -> bool:
    """Whether the chain read from its free end has the same parameters.

    Link ``i`` must equal link ``n+1-i`` walked from its other end (same length,
    mass, inertia, COM ``l - c``), so that the legs swap without changing the
    model (notes section 1; same test as ``Walker.is_symmetric``).
    """
    return _asymmetry(model, rtol) is None


def walker_legs(params) -> tuple[tuple[int, ...], int, tuple[int, ...]]:
    """The legs of a tree walker: ``(path, hip_link, others)`` or ``ParameterError``.

    ``path`` are the links from the stance foot to the swing foot (0-based),
    an even number ``2 h`` of them: the stance leg ``path[:h]`` and the swing
    leg ``path[h:]``; the hip is the distal end of ``hip_link = path[h-1]``.
    ``others`` are the remaining links (a torso ...); each must hang from the
    hip or from another of them, so that they stay where they are when the
    legs swap. A chain is a tree with ``others = ()``.
    """
    path = tuple(params.path())
    others = tuple(i for i in range(params.n) if i not in path)
    if not others:
        return path, path[(len(path) - 1) // 2] if path else 0, ()
    if len(path) % 2:
        raise ParameterError(f"the path from the stance foot to the swing foot has {len(path)} links: the two legs"
                             " of a walker need the same number of links")
    hip = path[len(path) // 2 - 1]
    for i in others:
        p = params.parents[i]
        if p != hip and p not in others:
            raise ParameterError(f"link {i + 1} hangs from link {p + 1}, not from the hip (the distal end of link"
                                 f" {hip + 1}) or a link above it: the legs cannot swap around it")
    return path, hip, others


def _asymmetry(model: Model, rtol: float) -> str | None:
    _check_model(model)
    if not model.params.is_chain:
        try:
            path, _hip, _others = walker_legs(model.params)
        except ParameterError as exc:
            return str(exc)
        links = [model.params.links[i] for i in path]
        n = len(links)
        for i, a in enumerate(links):
            b = links[n - 1 - i].reversed()
            for attr in ("length", "mass", "com", "inertia"):
                x, y = getattr(a, attr), getattr(b, attr)
                if abs(x - y) > rtol * max(abs(x), abs(y), 1e-300):
                    return (f"leg link {path[i] + 1} {attr} = {x!r} but link {path[n - 1 - i] + 1} read from its"
                            f" other end has {y!r}")
        return None
    links = model.params.links
    n = len(links)
    for i, a in enumerate(links):
        b = links[n - 1 - i].reversed()
        for attr in ("length", "mass", "com", "inertia"):
            x, y = getattr(a, attr), getattr(b, attr)
            if abs(x - y) > rtol * max(abs(x), abs(y), 1e-300):
                return (f"link {i + 1} {attr} = {x!r} but link {n - i} read from its other end has {y!r}")
    return None


def relabel(model: Model, q, dq=None, *,
            rtol: float = _SYM_RTOL) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    r"""Swap stance and swing leg of a symmetric chain (walk it from its other end).

    Chain coordinates (notes section 1; Grizzle et al. 2001, the coordinate
    relabeling ``R``)::

        theta'_1 = phi_n + pi          (wrapped into (-pi, pi])
        theta'_j = -theta_{n+2-j}      (j >= 2; the representative mod 2 pi nearest theta_{n+2-j},
                                        so a hip near pi stays near pi)
        dtheta'_1 = dphi_n,  dtheta'_j = -dtheta_{n+2-j}

    ``phi_n`` the absolute angle of the last link. Applied in the model's robot
    coordinates (``to_chain`` / ``from_chain``); agrees bit for bit with
    ``Walker.relabel`` except at the tie ``phi_n = 0``, where ``Walker.relabel``
    returns ``-pi`` and this function ``pi``. Positions only: the velocity jump of the impact is
    :func:`impact`.

    Parameters
    ----------
    model : Model
        A symmetric chain (:func:`is_symmetric`), else ``ParameterError``.
    q : array_like, shape (n,)
        Robot coordinates [rad].
    dq : array_like, shape (n,), optional
        Velocities [rad/s].

    Returns
    -------
    q_new : ndarray, shape (n,)
        or ``(q_new, dq_new)`` when ``dq`` is given.
    """
    why = _coefficients(model).asymmetry if rtol == _SYM_RTOL else _asymmetry(model, rtol)
    if why is not None:
        raise ParameterError(f"{model.name}: relabel needs a symmetric walker (link i = link n+1-i reversed): {why}")
    n = model.n
    if not model.params.is_chain:
        return _relabel_tree(model, q, dq)
    th = model.coords.to_chain(_vec(q, n, "q"))
    new = np.empty(n)
    new[0] = math.remainder(float(th.sum()) - math.pi, 2 * math.pi)   # phi_n + pi = phi_n - pi (mod 2 pi)
    if new[0] <= -math.pi:         # remainder's tie (phi_n = 0 exactly) gives -pi: keep (-pi, pi]
        new[0] += 2 * math.pi
    for j in range(1, n):
        v = -th[n - j]
        v += 2 * math.pi * round((th[n - j] - v) / (2 * math.pi))
        new[j] = v
    q_new = model.coords.from_chain(new)
    if dq is None:
        return q_new
    dth = model.coords.to_chain(_vec(dq, n, "dq"))
    dnew = np.empty(n)
    dnew[0] = dth.sum()
    dnew[1:] = -dth[:0:-1]
    return q_new, model.coords.from_chain(dnew)


def _near(v: float, ref: float) -> float:
    """The representative of ``v`` mod 2 pi nearest ``ref``."""
    return v + 2 * math.pi * round((ref - v) / (2 * math.pi))


def _relabel_tree(model: Model, q, dq=None):
    r""":func:`relabel` of a tree walker (:func:`walker_legs`): the legs swap, the other links stay.

    Along the legs ``path = (P_0 .. P_{2h-1})`` as for a chain::

        theta'_{P_0} = phi_{P_{2h-1}} + pi,   theta'_{P_j} = -theta_{P_{2h-j}}   (j >= 1)

    A link ``t`` on the hip keeps its absolute angle: its parent, link
    ``P_{h-1}``, now has ``phi' = phi_{P_h} + pi``, so
    ``theta'_t = theta_t - theta_{P_h} - pi`` (representative nearest
    ``theta_t``), ``dtheta'_t = dtheta_t - dtheta_{P_h}``; links further up keep
    their relative angles.
    """
    params = model.params
    n = model.n
    path, hip, others = walker_legs(params)
    L = len(path)
    th = model.coords.to_chain(_vec(q, n, "q"))
    phi = params.ancestor_table() @ th
    new = th.copy()
    new[path[0]] = math.remainder(float(phi[path[-1]]) - math.pi, 2 * math.pi)
    if new[path[0]] <= -math.pi:
        new[path[0]] += 2 * math.pi
    for j in range(1, L):
        new[path[j]] = _near(-th[path[L - j]], th[path[L - j]])
    first = path[L // 2]                      # the swing leg's first link, P_h
    for t in others:
        if params.parents[t] == hip:
            new[t] = _near(th[t] - th[first] - math.pi, th[t])
    q_new = model.coords.from_chain(new)
    if dq is None:
        return q_new
    dth = model.coords.to_chain(_vec(dq, n, "dq"))
    dnew = dth.copy()
    dnew[path[0]] = float((params.ancestor_table() @ dth)[path[-1]])
    for j in range(1, L):
        dnew[path[j]] = -dth[path[L - j]]
    for t in others:
        if params.parents[t] == hip:
            dnew[t] = dth[t] - dth[first]
    return q_new, model.coords.from_chain(dnew)


def ground_reaction_along(model: Model, q, dq, ddq, slope: float = 0.0) -> np.ndarray:
    """Stance-foot ground reaction ``(tangential, normal)`` (2, N) [N] at N states, chains and trees.

    Newton, ``F = M (a_G + g e_y)`` with ``M a_G = sum_k omega_k (t_k ddphi_k -
    e_k dphi_k^2)`` (:func:`ground_reaction`), vectorized; ``q, dq, ddq``
    (n, N) robot coordinates; ``phi = T theta`` with the ancestor table.
    """
    co = _coefficients(model)
    g = _slope(slope)
    inv = co.inverse
    T = co.T if co.T is not None else _tri(co.n)
    phi, dphi, ddphi = T @ np.asarray(q, float)[inv], T @ np.asarray(dq, float)[inv], T @ np.asarray(ddq, float)[inv]
    s, c = np.sin(phi), np.cos(phi)
    w2 = dphi * dphi
    fx = co.omega @ (c * ddphi - s * w2)
    fy = co.omega @ (-s * ddphi - c * w2) + co.weight
    cg, sg = math.cos(g), math.sin(g)
    return np.stack((cg * fx - sg * fy, sg * fx + cg * fy))


def swing_foot_height(model: Model, q, slope: float = 0.0) -> float:
    """Height of the swing foot above the ground line through the stance foot [m].

    ``h = y cos gamma + x sin gamma`` with ``(x, y)`` the swing foot relative to
    the stance foot (the normal ground-frame component; module docstring).
    """
    _check_model(model)
    g = _slope(slope)
    x, y = model.foot_position(q)
    return float(y * math.cos(g) + x * math.sin(g))


def _tau(model: Model, tau) -> np.ndarray:
    return np.zeros(model.m) if tau is None else _vec(tau, model.m, "tau")


def ground_reaction(model: Model, q, dq, tau=None, *, slope: float = 0.0) -> np.ndarray:
    r"""Contact force of the ground on the stance foot in single support (Newton).

    ``F = M (a_G + g e_y)``: the only external forces are gravity and the
    contact force, so the total mass ``M`` times the acceleration of the centre
    of mass ``a_G`` equals their sum. ``a_G`` from the model's forward
    dynamics and the chain kinematics::

        a_ci = sum_{k<i} l_k (t_k ddphi_k - e_k dphi_k^2) + c_i (t_i ddphi_i - e_i dphi_i^2)

    summed over the links as ``M a_G = sum_k omega_k (t_k ddphi_k - e_k dphi_k^2)``,
    ``omega_k = m_k c_k + l_k sum_{i>k} m_i``.

    Parameters
    ----------
    model : Model
    q, dq : array_like, shape (n,)
        State, robot coordinates [rad, rad/s].
    tau : array_like, shape (m,), optional
        Motor torques [N m] (default zero).
    slope : float, keyword-only
        Ground slope [rad] for the components.

    Returns
    -------
    ndarray, shape (2,)
        ``(tangential, normal)`` ground frame [N].
    """
    co = _coefficients(model)
    n = co.n
    q = _vec(q, n, "q")
    dq = _vec(dq, n, "dq")
    g = _slope(slope)
    ddq = model.forward_dynamics(q, dq, _tau(model, tau))
    inv = co.inverse
    if co.T is None:
        phi = np.cumsum(q[inv])
        dphi = np.cumsum(dq[inv])
        ddphi = np.cumsum(ddq[inv])
    else:
        phi, dphi, ddphi = co.T @ q[inv], co.T @ dq[inv], co.T @ ddq[inv]
    s, c = np.sin(phi), np.cos(phi)
    # M a_G = sum_i m_i a_ci = sum_k omega_k d^2 e_k / dt^2, d^2 e_k/dt^2 = t_k ddphi_k - e_k dphi_k^2
    w2 = dphi * dphi
    fx = float(co.omega @ (c * ddphi - s * w2))
    fy = float(co.omega @ (-s * ddphi - c * w2)) + co.weight
    cg, sg = math.cos(g), math.sin(g)
    return np.array([cg * fx - sg * fy, sg * fx + cg * fy])


def _hessians(model: Model, q: np.ndarray) -> np.ndarray:
    """Second derivatives of the COM positions, chain coordinates, (n, n, n, 2).

    ``H[i, j, k] = d^2 r_ci / d theta_j d theta_k = -(sum_{r=max(j,k)}^{i-1} l_r e_r + c_i e_i)``
    for ``max(j, k) <= i``, else 0.
    """
    n, L, _m, c, _I, _g = _unpack(model)
    if not model.params.is_chain:
        # H[i, j, k] = -sum_r w[i, r] T[r, j] T[r, k] e_r  (r on link i's path, in both subtrees)
        T, w, _f = _tree_tables(model.params)
        phi = T @ model.coords.to_chain(q)
        e = np.stack((np.sin(phi), np.cos(phi)), axis=1)
        return -np.einsum("ir,rj,rk,rx->ijkx", w, T, T, e)
    phi = np.cumsum(model.coords.to_chain(q))
    e = np.stack((np.sin(phi), np.cos(phi)), axis=1)
    P = np.zeros((n + 1, 2))
    np.cumsum(L[:, None] * e, axis=0, out=P[1:])
    # K[i, r] = -(P[i] - P[r] + c_i e_i) for r <= i
    Kr = -(P[:n, None, :] - P[None, :n, :] + (c[:, None] * e)[:, None, :]) * _tri(n)[:, :, None]
    idx = np.maximum.outer(np.arange(n), np.arange(n))
    return Kr[:, idx, :]


def ground_reaction_multiplier(model: Model, q, dq, tau=None, *, slope: float = 0.0,
                               return_ddq: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    r"""Stance-foot contact force as the Lagrange multiplier of the extended model.

    The extended model (``q_e = (q, p)``, module docstring) with the stance foot
    held, ``E_st = d p / d q_e = [0  I_2]``, ``E_st ddq_e + dE_st dq_e = 0``
    (``dE_st = 0``)::

        [ D_e  -E_st^T ] [ ddq_e  ]   [ B_e tau - C_e(q, dq_e) dq_e - G_e ]
        [ E_st  0      ] [ lambda ] = [ 0                                 ]

    ``C_e dq_e`` from the Christoffel symbols of ``D_e`` (analytic
    derivatives of the COM Jacobians, :func:`_hessians`), ``G_e`` the gradient
    of ``P = g sum_i m_i (p_y + y_ci)``. Nothing here uses the compiled
    kernels: an independent check of :func:`ground_reaction`.

    Parameters
    ----------
    model : Model
    q, dq : array_like, shape (n,)
    tau : array_like, shape (m,), optional
    slope : float, keyword-only
    return_ddq : bool
        Also return the joint accelerations of the solve, (n,).

    Returns
    -------
    ndarray, shape (2,)
        ``lambda`` in the ground frame ``(tangential, normal)`` [N]
        (and ``ddq`` with ``return_ddq``).
    """
    n, _L, m, _c, _I, grav = _unpack(model)
    q = _vec(q, n, "q")
    dq = _vec(dq, n, "dq")
    tau = _tau(model, tau)
    De, _E = _extended(model, q)
    o = _order(model)
    _theta, _e, _t, _S, Jc, _Jf = _geometry(model, q)
    H = _hessians(model, q)[:, o][:, :, o]                    # (n, n, n, 2) robot coords
    J = Jc[:, o, :]                                           # (n links, n coords, 2)
    # dD_jl / dq_k over the extended coordinates; only q (not p) enters D_e
    # D_e = sum_i m_i Jbar_i^T Jbar_i + rotational part (constant), Jbar_i = [J_ci, I_2]
    Jbar = np.concatenate((J, np.broadcast_to(np.eye(2), (n, 2, 2))), axis=1)    # (n, n+2, 2)
    Hbar = np.zeros((n, n + 2, n, 2))                         # [i, j (extended), k, xy]
    Hbar[:, :n] = H
    dD = np.einsum("i,ijkx,ilx->jlk", m, Hbar, Jbar)
    dD = dD + dD.transpose(1, 0, 2)                           # dD[j, l, k] = d D_e[j, l] / d q_k
    v = np.concatenate((dq, np.zeros(2)))
    dDk = np.zeros((n + 2, n + 2, n + 2))
    dDk[:, :, :n] = dD
    # Christoffel: (C v)_j = sum_{l,k} (dD_jl/dq_k - 1/2 dD_lk/dq_j) v_l v_k
    Cv = np.einsum("jlk,l,k->j", dDk, v, v) - 0.5 * np.einsum("lkj,l,k->j", dDk, v, v)
    Ge = np.zeros(n + 2)
    Ge[:n] = grav * np.tensordot(m, J[:, :, 1], axes=1)
    Ge[n + 1] = grav * m.sum()
    Be = np.zeros(n + 2)
    Be[:n] = model.input_matrix() @ tau
    K = np.zeros((n + 4, n + 4))
    K[:n + 2, :n + 2] = De
    K[n:n + 2, n + 2:] = -np.eye(2)
    K[n + 2:, n:n + 2] = np.eye(2)
    rhs = np.zeros(n + 4)
    rhs[:n + 2] = Be - Cv - Ge
    x = np.linalg.solve(K, rhs)
    lam = to_ground_frame(x[n + 2:], slope)
    return (lam, x[:n]) if return_ddq else lam
