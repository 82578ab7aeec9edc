"""Robots given as a table of links (chains and trees): data files, inline scenario tables.

A link table is a TOML array of tables, one per link, in *tree order* (every
link after the one it hangs from)::

    [[robot.links]]
    name = "stance tibia"      # unique; used by parent and swing
    length = 0.4               # proximal joint to distal joint [m], > 0
    mass = 3.2                 # [kg], > 0
    com = 0.24                 # centre of mass on the link [m]
    com_from = "distal"        # which end com is measured from: "proximal" (default) or "distal"
    inertia = 0.20             # about the centre of mass [kg m^2], >= 0
    parent = "stance femur"    # the link whose distal end this one hangs from (name or 1-based
                               # index); omitted for the first link (the stance foot's)
    actuated = true            # motor at the proximal joint (default: link 1 passive, the rest actuated)
    motor_against = "torso"    # the link the motor pushes against (name or 1-based index, 0 for the
                               # ground; default: the parent, i.e. the motor turns this link's own joint)

and ``swing = "swing tibia"`` (the link whose distal end is the swing foot;
default the last link) and ``gravity`` beside ``links``. "Proximal" is the
end nearer the stance foot *in the tree*: the stance tibia's proximal end is
the foot, the swing tibia's the knee. ``com_from = "distal"`` lets a data file
carry a source's number unchanged when the source measures from the other end.
``motor_against`` makes a motor map: RABBIT's swing-hip motor sits between the
torso and the swing femur, while the tree joins the swing femur to the stance
femur (:class:`underwalk.model.params.ChainParams`, ``motor_against``).

Errors name the file and the key path of the bad value
(``file.toml: robot.links[2].mass = -1: ...``).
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

__all__ = ["LinkTable", "parse_links", "load_link_file", "data_path", "LINK_KEYS"]

#: keys of one ``[[robot.links]]`` table
LINK_KEYS = ("name", "length", "mass", "com", "com_from", "inertia", "parent", "actuated", "motor_against", "source")


@dataclass(frozen=True)
class LinkTable:
    """A robot read from a link table.

    Attributes
    ----------
    params : ChainParams
        Links in tree order, gravity, actuation, parents, swing link.
    name, description, source : str
        The robot's name and description; the file (and key) it came from.
    """

    params: ChainParams
    name: str
    description: str
    source: str


def data_path(name: str) -> Path:
    """Path of a shipped data file ``underwalk/data/<name>``."""
    return Path(str(resources.files("underwalk") / "data" / name))


def _where(src: str, key: str) -> str:
    return f"{src}: {key}" if src else key


def _link_index(val, names: list[str], key: str) -> int:
    """0-based index of the link ``val`` names (a link name or a 1-based index); ``key`` for the message."""
    if isinstance(val, str):
        if val not in names:
            raise ConfigError(f"{key} = {val!r}: no link of that name (links: {', '.join(names)})")
        return names.index(val)
    if isinstance(val, int) and not isinstance(val, bool) and 1 <= val <= len(names):
        return val - 1
    raise ConfigError(f"{key} = {V.show(val)}: a link name or a 1-based link index")


def parse_links(table: dict, src: str, where: str = "robot") -> LinkTable:
    """Check a link table (a parsed TOML table with ``links``, optional ``swing``, ``gravity``, ``name``).

    Parameters
    ----------
    table : dict
        The table that holds ``links`` (``[robot]`` of a data file or a scenario).
    src : str
        The file, for messages.
    where : str
        The table's key path, for messages.

    Returns
    -------
    LinkTable

    Raises
    ------
    ConfigError
        Naming ``src``, the key path and the value.
    """
    if not isinstance(table, dict):
        raise ConfigError(f"{_where(src, where)} = {V.show(table)}: must be a table")
    allowed = {"name", "description", "gravity", "links", "swing", "source", "actuators"}
    extra = sorted(set(table) - allowed)
    if extra:
        raise ConfigError(f"{_where(src, where)}.{extra[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
    raw = table.get("links")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{_where(src, where)}.links = {V.show(raw)}: must be a non-empty list of"
                          " [[" + where + ".links]] tables")
    limits.check("links", len(raw), f"{_where(src, where)}.links has {len(raw)} links, which")

    def num(d, key, w, **kw):
        if key not in d:
            raise ConfigError(f"{_where(src, w)}.{key} is missing")
        try:
            return V.number(d[key], f"{_where(src, w)}.{key}", **kw)
        except ParameterError as exc:
            raise ConfigError(str(exc)) from None

    names: list[str] = []
    links, parents, actuated = [], [], []
    against: list[tuple[int, object, str]] = []          # (link, value, key path), resolved after all names
    for i, d in enumerate(raw):
        w = f"{where}.links[{i}]"
        if not isinstance(d, dict):
            raise ConfigError(f"{_where(src, w)} = {V.show(d)}: must be a table")
        extra = sorted(set(d) - set(LINK_KEYS))
        if extra:
            raise ConfigError(f"{_where(src, w)}.{extra[0]}: unknown key (allowed: {', '.join(LINK_KEYS)})")
        name = d.get("name", f"link{i + 1}")
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"{_where(src, w)}.name = {V.show(name)}: must be a non-empty string")
        if name in names:
            raise ConfigError(f"{_where(src, w)}.name = {name!r}: a link of that name comes earlier (links[{names.index(name)}])")
        length = num(d, "length", w, lo=0.0, lo_open=True, unit="m")
        mass = num(d, "mass", w, lo=0.0, lo_open=True, unit="kg")
        com = num(d, "com", w, lo=0.0, hi=length, unit="m")
        inertia = num(d, "inertia", w, lo=0.0, unit="kg m^2")
        cf = d.get("com_from", "proximal")
        if cf not in ("proximal", "distal"):
            raise ConfigError(f"{_where(src, w)}.com_from = {V.show(cf)}: must be 'proximal' or 'distal'")
        if cf == "distal":
            com = length - com
        if "source" in d and not isinstance(d["source"], str):
            raise ConfigError(f"{_where(src, w)}.source = {V.show(d['source'])}: must be a string")
        par = d.get("parent")
        if i == 0:
            if par not in (None, "", 0):
                raise ConfigError(f"{_where(src, w)}.parent = {V.show(par)}: the first link hangs from the stance"
                                  " foot (leave parent out)")
            p = -1
        elif par is None:
            p = i - 1                                   # a chain by default
        elif isinstance(par, str):
            if par not in names:
                raise ConfigError(f"{_where(src, w)}.parent = {par!r}: no earlier link of that name"
                                  f" (earlier: {', '.join(names)})")
            p = names.index(par)
        elif isinstance(par, int) and not isinstance(par, bool):
            if not 1 <= par <= i:
                raise ConfigError(f"{_where(src, w)}.parent = {par}: a 1-based index of an earlier link, 1..{i}")
            p = par - 1
        else:
            raise ConfigError(f"{_where(src, w)}.parent = {V.show(par)}: a link name or a 1-based link index")
        act = d.get("actuated", i > 0)
        if not isinstance(act, bool):
            raise ConfigError(f"{_where(src, w)}.actuated = {V.show(act)}: must be true or false")
        if "motor_against" in d:
            against.append((i, d["motor_against"], w))
        names.append(name)
        links.append(Link(length, mass, com, inertia, name))
        parents.append(p)
        actuated.append(act)
    swing = _link_index(table.get("swing", names[-1]), names, f"{_where(src, where)}.swing")
    gravity = num(table, "gravity", where, lo=0.0, unit="m/s^2") if "gravity" in table else 9.81
    acts = table.get("actuators", {})
    if not isinstance(acts, dict):
        raise ConfigError(f"{_where(src, where)}.actuators = {V.show(acts)}: must be a table (data only)")
    for key, val in acts.items():          # data for other tools (friction, gears); only checked to be numbers
        for k, v in enumerate(val if isinstance(val, list) else [val]):
            try:
                V.number(v, f"{_where(src, where)}.actuators.{key}" + (f"[{k}]" if isinstance(val, list) else ""))
            except ParameterError as exc:
                raise ConfigError(str(exc)) from None
    for key in ("name", "description", "source"):
        if key in table and not isinstance(table[key], str):
            raise ConfigError(f"{_where(src, where)}.{key} = {V.show(table[key])}: must be a string")
    motor_against = list(parents)
    for i, val, w in against:
        key = f"{_where(src, w)}.motor_against"
        if isinstance(val, int) and not isinstance(val, bool) and val == 0:
            r = -1                     # the ground (as parent = 0 is for the first link)
        else:
            try:
                r = _link_index(val, names, key)
            except ConfigError as exc:
                raise ConfigError(f"{exc} (or 0, the ground)") from None
        if r != parents[i] and not actuated[i]:
            raise ConfigError(f"{key} = {V.show(val)}: {names[i]!r} has no motor (actuated = false)")
        if r == i:
            raise ConfigError(f"{key} = {V.show(val)}: a motor cannot push against its own link")
        motor_against[i] = r
    try:
        params = ChainParams(tuple(links), gravity, tuple(actuated), tuple(parents), swing, tuple(motor_against))
    except ParameterError as exc:
        raise ConfigError(f"{_where(src, where)}: {exc}") from None
    return LinkTable(params, table.get("name", Path(src).stem if src else "robot"), table.get("description", ""),
                     f"{src} [{where}]" if src else where)


def load_link_file(path: str | Path) -> LinkTable:
    """Read a robot data file whose ``[robot]`` table has ``[[robot.links]]`` (module docstring).

    Raises
    ------
    ConfigError
        The file is not a readable TOML file within the ``file_bytes`` bound,
        or a value is bad (message names the file and key).
    """
    path = Path(path)
    src = str(path)
    text = V.read_text_file(path, "robot file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{src}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{src}: not valid TOML here: nested too deeply for the parser") from None
    extra = sorted(set(data) - {"robot", "parameters", "scenario"})
    if extra:
        raise ConfigError(f"{src}: unknown table [{extra[0]}] (allowed: robot)")
    if "robot" not in data:
        raise ConfigError(f"{src}: [robot] is missing")
    try:
        return parse_links(data["robot"], src)
    except UnderwalkError as exc:
        msg = V.one_line(str(exc))
        raise ConfigError(msg if msg.startswith(src) else f"{src}: {msg}") from None
