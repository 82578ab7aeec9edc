"""What a sampled-data controller sees: encoders, measurement noise, velocity estimation.

A :class:`Sensor` turns the true state ``(q, dq)`` of the plant at a sample
instant into the controller's estimate ``(q_est, dq_est)``:

1. ``q_m = q + w``, ``w ~ N(0, noise_std^2)`` per coordinate (a numpy
   ``Generator`` seeded with ``seed``: the same seed gives the same noise);
2. encoder quantization, ``q_est = Delta round(q_m / Delta)`` with
   ``Delta = 2 pi / counts`` (counts per revolution per coordinate);
3. ``dq_est`` from the history of ``q_est`` (one of :data:`ESTIMATORS`).

The coordinates are the robot's (``model.coords``), each with its own counts:
an encoder on every coordinate, including the stance-foot angle that a real
robot reads from an IMU or from the contact geometry.

At :meth:`Sensor.reset` (each step's start) the history is filled as if the
robot had moved at the given velocity for the last samples,
``q_{-j} = q_est(0) - j T_s dq0``, and the filters start at steady state
``dq0``: the estimator starts from the post-impact velocity (the controller is
assumed to apply the impact map to its estimate at the strike).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError

__all__ = ["Sensor", "ESTIMATORS", "quantize"]

#: velocity estimators and what they compute from the measured positions q_k (sample period T)
ESTIMATORS = {
    "true": "the plant's true velocity (no estimation error; quantization and noise affect q only)",
    "backward": "backward difference (q_k - q_{k-1}) / T: the derivative at t_k - T/2",
    "five_point": "least-squares slope through the last five samples, (2 q_k + q_{k-1} - q_{k-3} - 2 q_{k-4}) / (10 T):"
                  " exact for straight lines, the derivative at t_k - 2T, noise gain sqrt(10)/(10 T)"
                  " (the five-point differentiator of RABBIT's controller)",
    "lowpass": "first-order low-pass of the backward difference, y_k = y_{k-1} + a (v_k - y_{k-1}),"
               " a = 1 - exp(-2 pi f_c T) (the ZOH discretization of 1 / (1 + s / (2 pi f_c)))",
    "butterworth": "Butterworth low-pass of the backward difference (scipy.signal.butter(order, f_c, fs = 1/T)),"
                   " applied sample by sample (direct form II transposed)",
}


def _per_joint(value, n: int, what: str, *, lo: float = 0.0, lo_open: bool = False, allow_none: bool = True):
    """``value`` (scalar or n values) as an (n,) float array, checked; None stays None."""
    if value is None:
        if allow_none:
            return None
        raise ParameterError(f"{what}: a value is needed")
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} = {value!r}: must be a number or {n} numbers") from None
    if arr.size == 1:
        arr = np.full(n, float(arr[0]))
    if arr.size != n:
        raise ParameterError(f"{what} = {value!r}: has {arr.size} entries, needs 1 or {n}")
    for i, v in enumerate(arr):
        if not math.isfinite(v) or (v <= lo if lo_open else v < lo):
            raise ParameterError(f"{what}[{i}] = {v!r}: must be finite and {'>' if lo_open else '>='} {lo:g}")
    return arr


def quantize(q: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Encoder reading ``Delta round(q / Delta)``, ``Delta = 2 pi / counts`` (n,) [rad]."""
    delta = 2.0 * math.pi / counts
    return np.round(q / delta) * delta


class Sensor:
    """Encoders, noise and a velocity estimator for ``n`` coordinates.

    Parameters
    ----------
    n : int
        Number of coordinates.
    counts : float or array (n,), optional
        Encoder counts per revolution (None: no quantization). RABBIT: 8192
        (Chevallereau et al., IEEE Control Systems Magazine 23(4), 2003).
    noise_std : float or array (n,), optional
        Standard deviation of the additive Gaussian noise on q [rad] (None or 0: none).
    seed : int, optional
        Seed of the noise's ``numpy.random.Generator`` (PCG64).
    estimator : str
        One of :data:`ESTIMATORS`.
    cutoff : float
        Cut-off frequency f_c of ``lowpass`` and ``butterworth`` [Hz].
    order : int
        Order of ``butterworth``.
    """

    def __init__(self, n: int, *, counts=None, noise_std=None, seed: int | None = None, estimator: str = "true",
                 cutoff: float = 50.0, order: int = 2):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError(f"n = {n!r}: the number of coordinates, an int >= 1")
        self.n = int(n)
        self.counts = _per_joint(counts, self.n, "counts", lo=1.0)
        if self.counts is not None and np.any(self.counts > 2.0 ** 60):
            raise ParameterError(f"counts = {counts!r}: at most 2^60 per revolution (finer is below float resolution)")
        self.noise_std = _per_joint(noise_std, self.n, "noise_std")
        if self.noise_std is not None and not np.any(self.noise_std > 0):
            self.noise_std = None
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ParameterError(f"seed = {seed!r}: an int >= 0")
        self.seed = None if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        if estimator not in ESTIMATORS:
            raise ParameterError(f"estimator = {estimator!r}: one of {', '.join(ESTIMATORS)}")
        self.estimator = estimator
        if not (isinstance(cutoff, (int, float)) and not isinstance(cutoff, bool) and math.isfinite(cutoff)
                and cutoff > 0):
            raise ParameterError(f"cutoff = {cutoff!r} Hz: must be a finite number > 0")
        self.cutoff = float(cutoff)
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 8:
            raise ParameterError(f"order = {order!r}: the Butterworth order, an int in 1..8")
        self.order = int(order)
        self.period = math.nan
        self._hist = np.zeros((5, self.n))    # q_est at k, k-1, ..., k-4
        self._y = np.zeros(self.n)
        self._z = np.zeros((self.order, self.n))

    @property
    def ideal(self) -> bool:
        """True when the controller sees the true state (no quantization, noise or estimation)."""
        return self.counts is None and self.noise_std is None and self.estimator == "true"

    def describe(self) -> dict:
        """The settings, JSON-ready."""
        return {"counts": None if self.counts is None else self.counts.tolist(),
                "noise_std": None if self.noise_std is None else self.noise_std.tolist(),
                "seed": self.seed, "estimator": self.estimator,
                "cutoff": self.cutoff if self.estimator in ("lowpass", "butterworth") else None,
                "order": self.order if self.estimator == "butterworth" else None}

    def _position(self, q: np.ndarray) -> np.ndarray:
        qm = q + self.rng.standard_normal(self.n) * self.noise_std if self.noise_std is not None else q.copy()
        return quantize(qm, self.counts) if self.counts is not None else qm

    def reset(self, q0, dq0, period: float) -> None:
        """Start a run at ``(q0, dq0)`` with sample period ``period`` [s] (see the module docstring)."""
        if not (math.isfinite(period) and period > 0):
            raise ParameterError(f"period = {period!r} s: must be finite and > 0")
        self.period = float(period)
        q0 = np.asarray(q0, dtype=np.float64)
        dq0 = np.asarray(dq0, dtype=np.float64)
        qe = quantize(q0, self.counts) if self.counts is not None else q0.copy()
        for j in range(5):
            self._hist[j] = qe - j * self.period * dq0
        self._y[:] = dq0
        if self.estimator == "butterworth":
            from scipy.signal import butter, lfilter_zi

            nyq = 0.5 / self.period
            if not self.cutoff < nyq:
                raise ParameterError(f"cutoff = {self.cutoff:g} Hz: must be below the Nyquist frequency"
                                     f" 1/(2 T_s) = {nyq:g} Hz")
            b, a = butter(self.order, self.cutoff, fs=1.0 / self.period)
            self._b, self._a = b, a
            # steady state for the constant input dq0 (scipy's lfilter_zi: the state after an infinite constant input)
            self._z = np.outer(lfilter_zi(b, a), dq0)
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * self.cutoff * self.period)

    def measure(self, q, dq) -> tuple[np.ndarray, np.ndarray]:
        """The estimate ``(q_est, dq_est)`` (n,), (n,) at the next sample from the true ``(q, dq)``."""
        if not math.isfinite(self.period):
            raise ParameterError("Sensor.measure before Sensor.reset(q0, dq0, period)")
        q = np.asarray(q, dtype=np.float64)
        qe = self._position(q)
        h = self._hist
        h[1:] = h[:-1].copy()
        h[0] = qe
        T = self.period
        est = self.estimator
        if est == "true":
            return qe, np.array(dq, dtype=np.float64)
        bd = (h[0] - h[1]) / T
        if est == "backward":
            return qe, bd
        if est == "five_point":
            return qe, (2.0 * h[0] + h[1] - h[3] - 2.0 * h[4]) / (10.0 * T)
        if est == "lowpass":
            self._y = self._y + self._alpha * (bd - self._y)
            return qe, self._y.copy()
        b, a, z = self._b, self._a, self._z
        y = b[0] * bd + z[0]
        m = self.order
        for i in range(m - 1):
            z[i] = b[i + 1] * bd + z[i + 1] - a[i + 1] * y
        z[m - 1] = b[m] * bd - a[m] * y
        return qe, y
