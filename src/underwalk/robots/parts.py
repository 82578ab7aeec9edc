"""Mass properties of links built from parts (thesis section 3.2.2).

Each link (a *segment*) is a list of parts along its axis: point masses and
slender bars (``I = m L^2 / 12`` about the bar's centre). The link's mass is
the sum, its centre of mass the mass-weighted mean position, and its moment of
inertia about the centre of mass the sum of each part's own inertia plus
``m d^2`` (parallel-axis theorem), ``d`` the part's distance from the link's
centre of mass.

The parts come from a TOML file (``underwalk/data/four_link_ctu.toml`` is the
CTU testbed; copy and edit it for another robot). Errors name the file and the
key path of the bad value.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .. import _validate as V
from .. import limits
from ..errors import ConfigError, ParameterError, UnderwalkError
from ..model.params import ChainParams, Link

__all__ = ["Part", "Segment", "PartsSpec", "load_parts", "ctu_parts_path"]

_SHAPES = ("point", "bar")


@dataclass(frozen=True)
class Part:
    """One part of a link: a point mass or a slender bar along the link."""

    name: str
    mass: float          # kg
    position: float      # m from the segment's origin end (bar: its centre)
    shape: str = "point"
    bar_length: float = 0.0  # m, bars only

    @property
    def own_inertia(self) -> float:
        """Inertia about the part's own centre [kg m^2]."""
        return self.mass * self.bar_length ** 2 / 12.0 if self.shape == "bar" else 0.0


@dataclass(frozen=True)
class Segment:
    """A link made of parts; positions measured from ``origin``."""

    name: str
    origin: str
    length: float
    parts: tuple[Part, ...]

    @property
    def mass(self) -> float:
        return sum(p.mass for p in self.parts)

    @property
    def com(self) -> float:
        """Centre of mass from the origin end [m]."""
        return sum(p.mass * p.position for p in self.parts) / self.mass

    @property
    def inertia(self) -> float:
        """Moment of inertia about the centre of mass [kg m^2]."""
        c = self.com
        return sum(p.own_inertia + p.mass * (p.position - c) ** 2 for p in self.parts)

    def breakdown(self) -> list[dict]:
        """Per part: mass, position, distance to the link COM and inertia contributions."""
        c = self.com
        rows = []
        for p in self.parts:
            d = p.position - c
            rows.append({"part": p.name, "shape": p.shape, "mass": p.mass, "position": p.position,
                         "distance": d, "own_inertia": p.own_inertia,
                         "parallel_axis": p.mass * d * d,
                         "inertia": p.own_inertia + p.mass * d * d})
        return rows

    def link(self, reversed_: bool = False, name: str | None = None) -> Link:
        link = Link(self.length, self.mass, self.com, self.inertia, name or self.name)
        return link.reversed(name or self.name) if reversed_ else link


@dataclass(frozen=True)
class PartsSpec:
    """A robot described by its parts: segments and the chain that uses them."""

    name: str
    description: str
    gravity: float
    segments: dict
    chain: tuple[tuple[str, bool, str], ...]   # (segment, reversed, link name)
    source: str

    def links(self) -> tuple[Link, ...]:
        return tuple(self.segments[s].link(rev, nm) for s, rev, nm in self.chain)

    def chain_params(self) -> ChainParams:
        return ChainParams(self.links(), self.gravity)

    def table(self) -> str:
        """Mass-properties breakdown per segment (the thesis's 3.2.2 calculation)."""
        out = [f"{self.name}: mass properties from {self.source}"]
        for seg in self.segments.values():
            out.append("")
            out.append(f"segment {seg.name!r}: length {seg.length * 100:.4f} cm, positions from the {seg.origin}")
            hdr = ("part", "shape", "mass [kg]", "pos [cm]", "d to COM [cm]",
                   "I own [kg cm^2]", "m d^2 [kg cm^2]", "I [kg cm^2]")
            rows = [hdr]
            for r in seg.breakdown():
                rows.append((r["part"], r["shape"], f"{r['mass']:.4f}", f"{r['position'] * 100:.2f}",
                             f"{r['distance'] * 100:+.4f}", f"{r['own_inertia'] * 1e4:.4f}",
                             f"{r['parallel_axis'] * 1e4:.4f}", f"{r['inertia'] * 1e4:.4f}"))
            w = [max(len(r[j]) for r in rows) for j in range(len(hdr))]
            out += ["  ".join(c.ljust(x) for c, x in zip(r, w)) for r in rows[:1]]
            out.append("  ".join("-" * x for x in w))
            out += ["  ".join(c.ljust(x) for c, x in zip(r, w)) for r in rows[1:]]
            out.append(f"total mass {seg.mass:.4f} kg; COM {seg.com * 100:.4f} cm from the {seg.origin} "
                       f"({(seg.length - seg.com) * 100:.4f} cm from the other end); "
                       f"MOI about COM {seg.inertia * 1e4:.4f} kg cm^2")
        out.append("")
        out.append("chain: " + " -> ".join(f"{nm} ({s}{', reversed' if rev else ''})"
                                             for s, rev, nm in self.chain))
        return "\n".join(out)


def ctu_parts_path() -> Path:
    """Path of the shipped CTU parts file."""
    return Path(str(resources.files("underwalk") / "data" / "four_link_ctu.toml"))


def _num(d: dict, key: str, where: str, src: str, *, positive=False, nonneg=False) -> float:
    if key not in d:
        raise ConfigError(f"{src}: {where}.{key} is missing")
    try:
        return V.number(d[key], f"{src}: {where}.{key}", lo=0.0 if (positive or nonneg) else None, lo_open=positive)
    except ParameterError as exc:
        raise ConfigError(str(exc)) from None


def _text(d: dict, key: str, where: str, src: str, default: str) -> str:
    v = d.get(key, default)
    if not isinstance(v, str):
        raise ConfigError(f"{src}: {where}.{key} = {V.show(v)}: must be a string")
    return v


def _check_keys(d: dict, allowed: set, where: str, src: str) -> None:
    if not isinstance(d, dict):
        raise ConfigError(f"{src}: {where} must be a table, got {V.show(d)}")
    extra = sorted(set(d) - allowed)
    if extra:
        raise ConfigError(f"{src}: unknown key {where}.{extra[0]} (allowed: {', '.join(sorted(allowed))})")


def _list(d: dict, key: str, where: str, src: str) -> list:
    v = d.get(key, [])
    if not isinstance(v, list):
        raise ConfigError(f"{src}: {where}.{key} = {V.show(v)}: must be a list of tables")
    return v


#: how far [m] a bar's end may stick out of its segment (rounding of the file's decimals)
_BAR_SLACK = 1e-9


def load_parts(path: str | Path | None = None) -> PartsSpec:
    """Read a parts file (default: the CTU testbed) and check every value.

    Raises
    ------
    ConfigError
        Naming the file, the key path and the value: a path that is not a
        readable UTF-8 regular file within the ``file_bytes`` bound, invalid
        TOML, a missing or unknown key, a value of the wrong type, a
        non-positive mass or length, a part or a bar that does not lie on its
        segment, more links or parts than the ``links`` / ``parts`` bounds of
        :mod:`underwalk.limits`.
    """
    path = Path(path) if path is not None else ctu_parts_path()
    src = str(path)
    text = V.read_text_file(path, "parts file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{src}: not valid TOML here: arrays or tables nested too deeply for the parser") from None
    try:
        return _build(data, path, src)
    except UnderwalkError as exc:
        msg = V.one_line(str(exc))
        raise ConfigError(msg if msg.startswith(src) else f"{src}: {msg}") from None


def _build(data: dict, path: Path, src: str) -> PartsSpec:
    _check_keys(data, {"robot", "segments"}, "(top level)", src)
    robot = data.get("robot", {})
    _check_keys(robot, {"name", "description", "gravity", "chain"}, "robot", src)
    segs_raw = data.get("segments")
    if not segs_raw:
        raise ConfigError(f"{src}: [segments] is missing or empty")
    if not isinstance(segs_raw, dict):
        raise ConfigError(f"{src}: segments = {V.show(segs_raw)}: must be a table of segments")
    limits.check("links", len(segs_raw), f"{src}: [segments] has {len(segs_raw)} segments, which")
    segments = {}
    for sname, sd in segs_raw.items():
        where = f"segments.{sname}"
        _check_keys(sd, {"origin", "length", "parts"}, where, src)
        length = _num(sd, "length", where, src, positive=True)
        parts_raw = _list(sd, "parts", where, src)
        limits.check("parts", len(parts_raw), f"{src}: {where}.parts has {len(parts_raw)} parts, which")
        parts = []
        for i, pd in enumerate(parts_raw):
            pw = f"{where}.parts[{i}]"
            _check_keys(pd, {"name", "mass", "position", "shape", "bar_length"}, pw, src)
            shape = pd.get("shape", "point")
            if shape not in _SHAPES:
                raise ConfigError(f"{src}: {pw}.shape = {V.show(shape)}: must be one of {_SHAPES}")
            mass = _num(pd, "mass", pw, src, positive=True)
            pos = _num(pd, "position", pw, src)
            if not (0.0 <= pos <= length):
                raise ConfigError(f"{src}: {pw}.position = {pos!r} m: must lie on the segment, in [0, {length}]")
            if shape == "bar":
                bl = _num(pd, "bar_length", pw, src, positive=True)
                lo, hi = pos - bl / 2, pos + bl / 2
                if lo < -_BAR_SLACK or hi > length + _BAR_SLACK:
                    raise ConfigError(f"{src}: {pw}.bar_length = {bl!r} m: a bar centred at {pos:g} m spans"
                                      f" [{lo:.6g}, {hi:.6g}] m, off the segment [0, {length:g}] m"
                                      f" ({where}.length)")
            else:
                if "bar_length" in pd:
                    raise ConfigError(f"{src}: {pw}.bar_length applies only to shape = 'bar' (this part is a point)")
                bl = 0.0
            parts.append(Part(_text(pd, "name", pw, src, f"part{i}"), mass, pos, shape, bl))
        if not parts:
            raise ConfigError(f"{src}: {where}.parts is empty: a segment needs at least one part")
        segments[sname] = Segment(sname, _text(sd, "origin", where, src, "origin"), length, tuple(parts))
    chain = []
    chain_raw = robot.get("chain") or [{"segment": s} for s in segments]
    if not isinstance(chain_raw, list):
        raise ConfigError(f"{src}: robot.chain = {V.show(chain_raw)}: must be a list of tables")
    limits.check("links", len(chain_raw), f"{src}: robot.chain has {len(chain_raw)} links, which")
    for i, cd in enumerate(chain_raw):
        cw = f"robot.chain[{i}]"
        _check_keys(cd, {"segment", "reversed", "name"}, cw, src)
        if "segment" not in cd:
            raise ConfigError(f"{src}: {cw}.segment is missing")
        s = cd["segment"]
        if not isinstance(s, str) or s not in segments:
            raise ConfigError(f"{src}: {cw}.segment = {V.show(s)}: no such segment (have {', '.join(segments)})")
        rev = cd.get("reversed", False)
        if not isinstance(rev, bool):
            raise ConfigError(f"{src}: {cw}.reversed = {V.show(rev)}: must be true or false")
        chain.append((s, rev, _text(cd, "name", cw, src, s)))
    gravity = _num(robot, "gravity", "robot", src, nonneg=True) if "gravity" in robot else 9.81
    try:
        spec = PartsSpec(_text(robot, "name", "robot", src, path.stem), _text(robot, "description", "robot", src, ""),
                         gravity, segments, tuple(chain), src)
        spec.links()
    except ParameterError as exc:
        raise ConfigError(f"{src}: {exc}") from None
    return spec
