"""``underwalk tune SCENARIO [--port P] [--host H]``: the live tuner in the browser (docs/tuner.md)."""

from __future__ import annotations

import ipaddress

__all__ = ["register"]


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _run(args) -> int:
    import importlib.util

    from .. import _validate as V
    from ..errors import ConfigError
    from ..scenario import load_scenario

    missing = [m for m in ("starlette", "uvicorn") if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError(f"underwalk tune needs {' and '.join(missing)}: pip install \"underwalk[tune]\"")
    port = V.integer(args.port, "--port", lo=0, hi=65535)
    from ..web.server import TuneSession, serve

    sc = load_scenario(args.scenario)
    session = TuneSession(sc)
    print(f"underwalk tune: preparing {sc.name} (the first run compiles the model if it is not cached)", flush=True)
    session.evaluate({})            # compile and check once before the page asks
    if not _is_loopback(args.host):
        print(f"underwalk tune: warning: --host {args.host} is not a loopback address: anyone who can reach it can"
              " run simulations on this machine (there is no login); see docs/tuner.md", flush=True)
    try:
        serve(session, args.host, port)
    except KeyboardInterrupt:
        pass
    print("underwalk tune: stopped", flush=True)
    return 0


def register(sub) -> None:
    from ..web.server import DEFAULT_PORT

    p = sub.add_parser("tune", help="live tuner in the browser: drag constraint points, re-simulate on every change",
                       description="Serve a local web page that shows the scenario's constraint functions with"
                       " their points to drag, the initial dq1, gains, stop rule and number of steps, and"
                       " re-simulates on every change (film strip, angles, velocities, torques, swing-foot"
                       " height, constraint error, status, the checks of 'underwalk check'). Undo, reset,"
                       " save as a scenario TOML that 'underwalk simulate' reproduces, pin two runs. Binds to"
                       " 127.0.0.1 unless --host says otherwise (docs/tuner.md).")
    p.add_argument("scenario", help="scenario name (e.g. thesis-lagrange4) or TOML file")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0: a free one)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1, this machine only; 0.0.0.0 exposes it to the network)")
    p.set_defaults(func=_run)
