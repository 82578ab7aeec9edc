r"""The passive compass-gait walker as a symmetric 2-link chain.

Goswami, Thuilot & Espiau (1998, IJRR 17(12)) and Drake's
``examples/compass_gait``: two straight legs of length ``l`` joined at the hip;
a point mass ``mH`` at the hip and a point mass ``m`` on each leg at ``a`` from
the foot, ``b = l - a`` from the hip. Parameters: ``data/compass_gait.toml``.

As a chain (conventions: :mod:`underwalk.model.chain`), chain coordinates::

    q1 = theta1   stance leg, absolute from the upward vertical (passive pivot at the foot)
    q2 = theta2   swing leg relative to the stance leg (pi with the legs together; actuated)

Half the hip mass sits on the hip end of each link, so the chain read from the
swing foot has the same parameters (the legs swap cleanly; a point mass at a
joint contributes the same whichever link carries it)::

    link 1 (stance, from the foot): mass m + mH/2, COM (m a + mH l / 2) / (m + mH/2),
    link 2 (swing, from the hip):   mass m + mH/2, COM  m b / (m + mH/2),
    inertia about the COM of each:  m d_m^2 + (mH/2) d_H^2 (parallel axis, point masses).

With Drake's numbers: 10 kg, COM 0.75 m from the foot (0.25 m from the hip),
``I = 0.625 kg m^2``. The hip joint carries the input column (a hip torque can
be applied); the passive walker applies none. The slope of the sources
(0.0525 rad) is stored as :attr:`CompassGait.default_slope` for scenarios; the
model itself does not depend on it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import ConfigError, ParameterError
from ..model.chain import CHAIN
from ..model.params import ChainParams, Link
from .four_link import Walker
from .parts import _check_keys, _num

__all__ = ["CompassGaitParams", "CompassGait", "compass_gait", "compass_gait_path", "load_compass_gait"]


@dataclass(frozen=True)
class CompassGaitParams:
    """Point-mass parameters of the compass gait (Goswami et al. 1998 notation).

    Attributes
    ----------
    mass_hip : float
        ``mH`` [kg], > 0.
    mass_leg : float
        ``m`` [kg] per leg, > 0.
    length_leg : float
        ``l`` [m], > 0.
    center_of_mass_leg : float
        ``b`` [m], distance of the leg mass from the hip, in ``[0, l]``.
    gravity : float
        [m/s^2], >= 0.
    slope : float
        Ground slope of the sources [rad] (scenario data, not the robot).
    source : str
        Where the numbers came from.
    """

    mass_hip: float = 10.0
    mass_leg: float = 5.0
    length_leg: float = 1.0
    center_of_mass_leg: float = 0.5
    gravity: float = 9.81
    slope: float = 0.0525
    source: str = "defaults"

    def __post_init__(self) -> None:
        w = self.source
        for key in ("mass_hip", "mass_leg", "length_leg"):
            v = getattr(self, key)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not np.isfinite(v) or v <= 0:
                raise ParameterError(f"{w}: {key} = {v!r}: must be a finite number > 0")
        b, L = self.center_of_mass_leg, self.length_leg
        if not isinstance(b, (int, float)) or isinstance(b, bool) or not np.isfinite(b) or not (0.0 <= b <= L):
            raise ParameterError(f"{w}: center_of_mass_leg = {b!r} m: must lie on the leg, in [0, length_leg = {L!r}]")
        g = self.gravity
        if not isinstance(g, (int, float)) or isinstance(g, bool) or not np.isfinite(g) or g < 0:
            raise ParameterError(f"{w}: gravity = {g!r} m/s^2: must be a finite number >= 0")
        s = self.slope
        if not isinstance(s, (int, float)) or isinstance(s, bool) or not np.isfinite(s) or abs(s) >= np.pi / 2:
            raise ParameterError(f"{w}: slope = {s!r} rad: must be a finite number in (-pi/2, pi/2)")

    @property
    def a(self) -> float:
        """Leg mass from the foot [m]."""
        return self.length_leg - self.center_of_mass_leg

    @property
    def b(self) -> float:
        """Leg mass from the hip [m]."""
        return self.center_of_mass_leg

    def links(self) -> tuple[Link, Link]:
        """The two chain links (stance leg from the foot, swing leg from the hip)."""
        m, mh, L, b = self.mass_leg, self.mass_hip, self.length_leg, self.b
        M = m + 0.5 * mh
        c_hip = m * b / M                      # COM from the hip end
        inertia = m * (b - c_hip) ** 2 + 0.5 * mh * c_hip ** 2
        stance = Link(L, M, L - c_hip, inertia, "stance leg")
        swing = Link(L, M, c_hip, inertia, "swing leg")
        return stance, swing


def compass_gait_path() -> Path:
    """Path of the shipped parameter file ``data/compass_gait.toml``."""
    return Path(str(resources.files("underwalk") / "data" / "compass_gait.toml"))


def load_compass_gait(path: str | Path | None = None) -> CompassGaitParams:
    """Read a compass-gait parameter file; errors name the file and the key."""
    path = Path(path) if path is not None else compass_gait_path()
    src = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{src}: no such compass-gait parameter file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: not valid TOML: {exc}") from None
    _check_keys(data, {"robot", "parameters", "scenario"}, "(top level)", src)
    _check_keys(data.get("robot", {}), {"name", "description"}, "robot", src)
    if "parameters" not in data:
        raise ConfigError(f"{src}: [parameters] is missing")
    par = data["parameters"]
    keys = ("mass_hip", "mass_leg", "length_leg", "center_of_mass_leg", "gravity")
    _check_keys(par, set(keys), "parameters", src)
    vals = {k: _num(par, k, "parameters", src, positive=k != "center_of_mass_leg" and k != "gravity",
                    nonneg=k in ("center_of_mass_leg", "gravity")) for k in keys}
    scen = data.get("scenario", {})
    _check_keys(scen, {"slope"}, "scenario", src)
    slope = _num(scen, "slope", "scenario", src) if "slope" in scen else CompassGaitParams.slope
    try:
        return CompassGaitParams(**vals, slope=slope, source=src)
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None


class CompassGait(Walker):
    """The compass-gait :class:`Walker` (2 links); the hip is joint 1."""

    compass: CompassGaitParams
    default_slope: float

    def hip_position(self, q) -> np.ndarray:
        """Hip joint (between the two legs), (2,) [m]."""
        return self.joint_positions(q)[1]

    def describe(self) -> str:
        """The chain table plus the point-mass parameters it was built from."""
        cp = self.compass
        return (super().describe()
                + f"\npoint-mass model (Goswami et al. 1998): mH = {cp.mass_hip:g} kg at the hip, m = {cp.mass_leg:g} kg"
                  f" per leg at a = {cp.a:g} m from the foot (b = {cp.b:g} m from the hip), l = {cp.length_leg:g} m;"
                  f" half of mH on each link's hip end\nslope of the sources: {cp.slope:g} rad (scenario data);"
                  f" parameters from {cp.source}")


def compass_gait(params_file: str | Path | None = None, *, mass_hip: float | None = None,
                 mass_leg: float | None = None, length_leg: float | None = None,
                 center_of_mass_leg: float | None = None, gravity: float | None = None) -> CompassGait:
    """The compass-gait walker of Goswami et al. (1998) / Drake, a symmetric 2-link chain.

    Parameters
    ----------
    params_file : path, optional
        Parameter TOML (default: the shipped ``data/compass_gait.toml``).
    mass_hip, mass_leg, length_leg, center_of_mass_leg, gravity : float, optional
        Override single values of the file [kg, kg, m, m from the hip, m/s^2].

    Returns
    -------
    CompassGait
        Chain coordinates ``q = (theta1, theta2)`` (module docstring); hip
        actuated; ``.compass`` the point-mass parameters, ``.default_slope``
        the sources' slope [rad].
    """
    base = load_compass_gait(params_file)
    over = {k: v for k, v in (("mass_hip", mass_hip), ("mass_leg", mass_leg), ("length_leg", length_leg),
                              ("center_of_mass_leg", center_of_mass_leg), ("gravity", gravity)) if v is not None}
    cp = base if not over else CompassGaitParams(
        **{**{k: getattr(base, k) for k in ("mass_hip", "mass_leg", "length_leg", "center_of_mass_leg",
                                             "gravity", "slope")}, **over},
        source=f"{base.source} with overrides {', '.join(sorted(over))}")
    params = ChainParams(cp.links(), cp.gravity, (False, True))
    model = CompassGait(params, CHAIN(2), name="compass-gait")
    model.compass = cp
    model.default_slope = cp.slope
    return model
