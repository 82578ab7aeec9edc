"""Any robot by name or file: shipped names, parts files, link-table files, URDF files, inline link tables.

:func:`resolve` is what a scenario's ``[scenario] robot`` and ``underwalk robot
show`` use::

    robot = "rabbit"                       # a shipped robot (underwalk.robots.NAMES)
    robot = "my_robot.toml"                # a parts file ([segments], robot.chain) or a
                                           # link table ([[robot.links]], underwalk.robots.links)
    robot = "five_link_walker.urdf"        # a planar URDF (underwalk.robots.urdf); .urdf or .xml

Relative paths are taken relative to the scenario file's directory (``base``).
:func:`inline` builds the robot of a scenario's own ``[robot]`` table
(``[[robot.links]]``, ``swing``, ``gravity``, ``name``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from .. import _validate as V
from ..errors import ConfigError
from ..model.chain import CHAIN

__all__ = ["resolve", "inline", "is_path"]

_URDF = (".urdf", ".xml")


def is_path(spec: str) -> bool:
    """Whether ``spec`` names a file rather than a shipped robot (it has a file suffix or a directory part)."""
    p = Path(spec)
    return p.suffix.lower() in (".toml", *_URDF) or len(p.parts) > 1


def resolve(spec: str, base: str | Path | None = None, coordinates: str | None = None):
    """The robot named by ``spec`` (module docstring).

    Parameters
    ----------
    spec : str
        A name of :data:`underwalk.robots.NAMES` or a file path.
    base : path, optional
        Directory that relative paths are taken from (default: the working directory).
    coordinates : {"thesis", "chain"}, optional
        For the 4-link walkers and 4-link parts files (default "thesis"); the others have one
        set of coordinates and ignore it (as ``robots.get`` always did).

    Raises
    ------
    ConfigError, ParameterError
        An unknown name, a missing file, a bad value in it (the message names the file and key).
    """
    from . import NAMES, get
    from .four_link import Walker, four_link_ctu, four_link_ideal

    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"robot = {V.show(spec)}: a robot name ({', '.join(NAMES)}) or a file path")
    key = spec.strip().lower().replace("_", "-")
    if not is_path(spec):
        if key == "four-link-ctu":
            return four_link_ctu(coordinates=coordinates or "thesis")
        if key == "four-link-ideal":
            return four_link_ideal(coordinates=coordinates or "thesis")
        return get(spec)
    path = Path(spec)
    if not path.is_absolute() and base is not None:
        path = Path(base) / path
    if path.suffix.lower() in _URDF:
        from .urdf import urdf_walker

        return urdf_walker(path)
    text = V.read_text_file(path, "robot file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML here: nested too deeply for the parser") from None
    if "segments" in data:
        from .parts import load_parts

        spec_ = load_parts(path)
        if len(spec_.chain) == 4:
            return four_link_ctu(path, coordinates=coordinates or "thesis")
        model = Walker(spec_.chain_params(), CHAIN(len(spec_.chain)), name=spec_.name)
        model.parts = spec_
        return model
    if isinstance(data.get("robot"), dict) and "links" in data["robot"]:
        from .links import load_link_file
        from .literature import tree_walker

        return tree_walker(load_link_file(path))
    raise ConfigError(f"{path}: neither a parts file ([segments]) nor a link table ([[robot.links]]) nor a URDF"
                      " (.urdf, .xml)")


def inline(table: dict, src: str, coordinates: str | None = None):
    """The robot of a scenario's ``[robot]`` table (``[[robot.links]]``; :mod:`underwalk.robots.links`).

    ``coordinates = "thesis"`` (a 4-link serial chain only) gives the thesis's chapter-4
    order like :func:`underwalk.robots.four_link_ctu`, so a named four-link walker written
    out as its link table keeps its coordinates; otherwise tree coordinates.
    """
    from .links import parse_links
    from .literature import tree_walker

    lt = parse_links(table, src, "robot")
    if coordinates in (None, "chain", "tree"):
        return tree_walker(lt)
    from .four_link import Walker, _coords

    if lt.params.n != 4 or not lt.params.is_chain:
        raise ConfigError(f"{src}: scenario.coordinates = {coordinates!r} applies to a 4-link serial chain; this"
                          f" [robot] table has {lt.params.n} links{'' if lt.params.is_chain else ' in a tree'}"
                          " (leave coordinates out: tree coordinates)")
    model = Walker(lt.params, _coords(coordinates), name=lt.name)
    model.source, model.description = lt.source, lt.description
    return model
