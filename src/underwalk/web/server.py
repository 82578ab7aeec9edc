"""The live tuner's server: a small ASGI app (Starlette) with one WebSocket, served by uvicorn.

:class:`TuneSession` holds the loaded scenario and turns the page's tables into a
run: validated like a file (:func:`underwalk.web.protocol.merge_tables`), simulated
with the same code paths as ``underwalk simulate`` (one step,
:meth:`Scenario.prepare`) and ``underwalk walk`` (more steps,
:func:`underwalk.walking.walker_from_scenario`), checked like ``underwalk check``.

:func:`create_app` serves the page (static files shipped in the package) and the
WebSocket ``/ws``. Simulations run off the event loop in one worker thread
(``run_in_executor``); per connection only the newest pending request is kept, so a
drag that sends 60 inputs a second never builds a backlog: while one run computes,
each new input replaces the one waiting.
"""

from __future__ import annotations

import asyncio
import json
import time
from concurrent.futures import ThreadPoolExecutor
from importlib import resources

from ..errors import ConfigError, UnderwalkError
from . import protocol as P

__all__ = ["TuneSession", "create_app", "serve", "DEFAULT_PORT"]

DEFAULT_PORT = 8765
#: uvicorn closes a connection whose frame is above this [bytes]; frames between
#: protocol.MAX_MESSAGE_BYTES and this get an error message instead
TRANSPORT_MAX_BYTES = 1024 * 1024


class TuneSession:
    """The scenario being tuned and the runs made of it.

    Parameters
    ----------
    scenario : Scenario
        From :func:`underwalk.scenario.load_scenario`; method ``three-constraints``
        or ``passive`` (the embedding's constraints are designed, not drawn).

    Raises
    ------
    ConfigError
        Method ``embedding``; anything the scenario's own run raises.
    """

    def __init__(self, scenario):
        if scenario.method == "embedding":
            raise ConfigError(f"{scenario.source}: underwalk tune edits virtual constraints; method = 'embedding'"
                              " designs its own (use a three-constraints or passive scenario)")
        self.scenario = scenario
        self.model = scenario.robot()
        self.names = list(self.model.coords.names)
        self.expanded = None
        if scenario.method != "passive":
            self.expanded = P.expand_constraints(scenario.constraints(), self.names)
        self.base_tables = {k: v for k, v in scenario.data.items() if k in P.EDITABLE_TABLES}
        #: whether runs have checks (not for a passive scenario: no constraints)
        self.has_checks = scenario.method != "passive"
        if self.expanded is not None:
            self.base_tables["constraints"] = self.expanded

    def hello(self) -> dict:
        """The first message: what the page needs to build its controls."""
        sc = self.scenario
        return {"type": "hello", "name": sc.name, "source": str(sc.source), "method": sc.method,
                "robot": self.model.name, "names": self.names,
                "actuated": [self.names[i] for i in self.model.actuated_indices],
                "editable_constraints": self.expanded is not None, "tables": self.base_tables,
                "max_message_bytes": P.MAX_MESSAGE_BYTES}

    def scenario_of(self, tables: dict):
        """The :class:`Scenario` of the page's ``tables`` (checked like a file)."""
        from ..scenario import Scenario

        data = P.merge_tables(self.scenario.data, tables, expanded=self.expanded)
        sc = Scenario(data, P.PAGE_SOURCE, _robot=self.model)
        if self.walks(sc) and "steps" not in data.get("walk", {}):
            # the walker's own default is 10 steps: say the page's number in the file, so that
            # `underwalk walk` on a saved file walks as many steps as the page did
            data.setdefault("walk", {})["steps"] = self.steps_of(sc)
        return sc

    @staticmethod
    def steps_of(sc) -> int:
        """Steps to walk: ``[walk] steps`` (default 1; a passive scenario always walks, default 10)."""
        walk = sc.data.get("walk", {})
        if sc.method == "passive":
            return int(walk.get("steps", 10))
        return int(walk.get("steps", 1))

    @classmethod
    def walks(cls, sc) -> bool:
        """Whether the run takes the path of ``underwalk walk``: more than one step, a passive
        scenario, or a ``[realloop]`` table (the sampled loop, torque limits: only the walker has them)."""
        return sc.method == "passive" or bool(sc.data.get("realloop")) or cls.steps_of(sc) > 1

    def evaluate(self, tables: dict) -> dict:
        """Validate, simulate and check ``tables``; the ``result`` message (without ``seq``).

        The same as :meth:`evaluate_run` with its ``checks`` filled in.

        Raises
        ------
        ConfigError
            Invalid input (the message names ``page``, the key and the value).
        """
        out, checks = self.evaluate_run(tables)
        out["checks"] = checks()
        return out

    def evaluate_run(self, tables: dict):
        """Validate and simulate ``tables``: the ``result`` message and a callable for its checks.

        The server sends the run first and the checks of ``underwalk check`` (about
        10 ms more on the CTU 4-link) in a second message, so the step is redrawn
        before they are computed.

        Returns
        -------
        result : dict
            ``{"type": "result", "run", "constraints", "checks": None, "timing_ms"}``.
        checks : callable
            ``checks() -> dict or None``: :func:`underwalk.web.protocol.check_payload`
            (None for a passive scenario).

        Raises
        ------
        ConfigError
            Invalid input (the message names ``page``, the key and the value).
        """
        from ..walking import walker_from_scenario

        t0 = time.perf_counter()
        sc = self.scenario_of(tables)
        steps = self.steps_of(sc)
        cset = None if sc.method == "passive" else sc.constraints()
        try:
            if not self.walks(sc):
                run = P.run_payload(sc.prepare()())          # the path of `underwalk simulate`
                run["reproduce"] = "underwalk simulate FILE --json"
            else:
                run = P.walk_payload(walker_from_scenario(sc).run(), cset)   # the path of `underwalk walk`
                run["reproduce"] = "underwalk walk FILE --json"
        except ConfigError:
            raise
        except UnderwalkError as exc:
            raise ConfigError(f"{P.PAGE_SOURCE}: {exc}") from None
        run["steps"] = steps
        t1 = time.perf_counter()
        out = {"type": "result", "run": run, "checks": None, "constraints": None}
        if cset is not None:
            ini_q1 = float(sc.data["initial"]["q"][0])
            target = sc.data.get("target", {}).get("end")
            q1_end = float(target[0]) if target else float(cset.domain[1])
            out["constraints"] = P.constraint_views(cset, self.names, sc.data["constraints"]
                                                    if "preset" not in sc.data["constraints"] else self.expanded,
                                                    ini_q1, max(q1_end, ini_q1 + 1e-3))
        out["timing_ms"] = {"simulate": 1e3 * (t1 - t0), "total": 1e3 * (time.perf_counter() - t0)}

        def checks():
            return None if cset is None else P.check_payload(self.model, cset, sc.data)

        return out, checks

    def save(self, tables: dict) -> dict:
        """The ``saved`` message: the scenario TOML of ``tables`` (without ``seq``).

        The text is the validated data the page's last run used, written with
        ``tomli_w`` (floats as their shortest round-trip form), so
        ``underwalk simulate`` (or ``underwalk walk`` with more than one step) on
        it computes the same numbers.
        """
        sc = self.scenario_of(tables)
        head = (f"# saved by underwalk tune from {self.scenario.source}\n"
                f"# reproduce: underwalk {'walk' if self.walks(sc) else 'simulate'}"
                " THIS_FILE --json\n")
        return {"type": "saved", "toml": head + sc.to_toml(), "filename": f"{self.scenario.name}-tuned.toml"}


def _origin_ok(websocket) -> bool:
    """A WebSocket from a page of this server (or from no page): blocks other sites' pages on the same machine."""
    origin = websocket.headers.get("origin")
    if origin is None:
        return True
    host = websocket.headers.get("host", "")
    return origin.split("://", 1)[-1].rstrip("/") == host


class _Connection:
    """One page: receives messages, keeps only the newest pending run, sends results in order."""

    def __init__(self, websocket, session: TuneSession, executor):
        self.ws, self.session, self.executor = websocket, session, executor
        self.pending = None
        self.wake = asyncio.Event()
        self.closed = False
        self.superseded = 0

    async def send(self, msg: dict) -> None:
        if not self.closed:
            await self.ws.send_text(json.dumps(msg, allow_nan=False))

    async def error(self, seq, message: str) -> None:
        await self.send({"type": "error", "seq": seq, "message": " ".join(str(message).split())})

    def _compute(self, msg: dict):
        """Runs in the worker thread: the reply as JSON text (errors included) and the checks to compute next."""
        seq = msg["seq"]
        checks = None
        try:
            out, checks = self.session.evaluate_run(msg["tables"])
        except UnderwalkError as exc:
            out = {"type": "error", "message": " ".join(str(exc).split())}
        except Exception as exc:    # noqa: BLE001 (the server keeps running; the page shows what broke)
            out = {"type": "error", "message": f"internal error: {type(exc).__name__}: {exc}"}
        out["seq"] = seq
        out["superseded"] = self.superseded
        return self._dumps(out, seq), checks

    def _compute_checks(self, seq: int, checks) -> str:
        t0 = time.perf_counter()
        try:
            out = {"type": "checks", "seq": seq, "checks": checks()}
        except UnderwalkError as exc:
            out = {"type": "checks", "seq": seq, "checks": {"error": str(exc), "ok": False, "problems": [str(exc)]}}
        except Exception as exc:    # noqa: BLE001
            out = {"type": "error", "seq": seq, "message": f"internal error in the checks: {type(exc).__name__}: {exc}"}
        out["timing_ms"] = 1e3 * (time.perf_counter() - t0)
        return self._dumps(out, seq)

    @staticmethod
    def _dumps(out: dict, seq) -> str:
        try:
            return json.dumps(out, allow_nan=False)
        except ValueError:
            return json.dumps({"type": "error", "seq": seq, "message": "internal error: a non-finite number in the"
                               " result"})

    async def worker(self) -> None:
        loop = asyncio.get_running_loop()
        while not self.closed:
            await self.wake.wait()
            self.wake.clear()
            msg, self.pending = self.pending, None
            if msg is None:
                continue
            text, checks = await loop.run_in_executor(self.executor, self._compute, msg)
            if self.closed:
                break
            await self.ws.send_text(text)
            # the checks of this run, unless a newer input already waits (then they would be stale at once)
            if checks is not None and self.session.has_checks and self.pending is None:
                text = await loop.run_in_executor(self.executor, self._compute_checks, msg["seq"], checks)
                if not self.closed:
                    await self.ws.send_text(text)

    async def handle(self, text) -> None:
        try:
            msg = P.parse_message(text)
        except UnderwalkError as exc:
            await self.error(None, str(exc))
            return
        if msg["type"] == "run":
            if self.pending is not None:
                self.superseded += 1
            self.pending = msg           # a newer input replaces the one still waiting
            self.wake.set()
        else:
            try:
                reply = self.session.save(msg["tables"])
            except UnderwalkError as exc:
                await self.error(msg["seq"], str(exc))
                return
            reply["seq"] = msg["seq"]
            await self.send(reply)


def create_app(session: TuneSession, *, executor: ThreadPoolExecutor | None = None):
    """The Starlette app: ``/`` the page, ``/static/...`` its files, ``/ws`` the WebSocket.

    Parameters
    ----------
    session : TuneSession
    executor : ThreadPoolExecutor, optional
        Where simulations run (default: one worker thread, so runs never overlap).
    """
    from starlette.applications import Starlette
    from starlette.responses import FileResponse, JSONResponse, Response
    from starlette.routing import Mount, Route, WebSocketRoute
    from starlette.staticfiles import StaticFiles
    from starlette.websockets import WebSocketDisconnect

    static = str(resources.files("underwalk.web") / "static")
    pool = executor or ThreadPoolExecutor(max_workers=1, thread_name_prefix="underwalk-tune")

    async def index(request):
        return FileResponse(f"{static}/index.html", headers={"Cache-Control": "no-store"})

    async def favicon(request):
        return Response(status_code=204)

    async def health(request):
        return JSONResponse({"ok": True, "scenario": session.scenario.name})

    async def ws_endpoint(websocket):
        if not _origin_ok(websocket):
            await websocket.close(code=1008)
            return
        await websocket.accept()
        conn = _Connection(websocket, session, pool)
        task = asyncio.create_task(conn.worker())
        try:
            await conn.send(session.hello())
            while True:
                msg = await websocket.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                data = msg.get("text")
                if data is None:
                    data = msg.get("bytes") or b""
                await conn.handle(data)
        except WebSocketDisconnect:
            pass
        finally:
            conn.closed = True
            conn.wake.set()
            task.cancel()

    routes = [Route("/", index), Route("/health", health), Route("/favicon.ico", favicon), WebSocketRoute("/ws", ws_endpoint),
              Mount("/static", StaticFiles(directory=static), name="static")]
    app = Starlette(routes=routes)
    app.state.session = session
    return app


def serve(session: TuneSession, host: str = "127.0.0.1", port: int = DEFAULT_PORT, *, log=print) -> None:
    """Bind ``host:port`` (port 0: a free one), print the address, serve until interrupted.

    Raises
    ------
    ConfigError
        The address cannot be bound (in use, not an address of this machine).
    """
    import socket

    import uvicorn

    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(128)            # connections wait in the backlog from the moment the address is printed
    except OSError as exc:
        sock.close()
        raise ConfigError(f"--host {host} --port {port}: cannot listen there: {exc.strerror or exc}") from None
    bound = sock.getsockname()[1]
    shown = f"[{host}]" if family == socket.AF_INET6 else host
    log(f"underwalk tune: {session.scenario.name} at http://{shown}:{bound}/ (Ctrl-C stops)", flush=True)
    config = uvicorn.Config(create_app(session), log_level="warning", ws_max_size=TRANSPORT_MAX_BYTES,
                            lifespan="off")
    uvicorn.Server(config).run(sockets=[sock])

