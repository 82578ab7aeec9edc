"""The live tuner's server and protocol, in process (starlette's TestClient; no browser, no socket)."""

from __future__ import annotations

import copy
import json
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

pytest.importorskip("starlette", reason="the tuner's server stack (pip install 'underwalk[tune]')")
try:
    import httpx2  # noqa: F401  (starlette's TestClient prefers it; with httpx alone it warns: deprecated there)
except ImportError:
    pytest.importorskip("httpx", reason="starlette's TestClient needs httpx2 (or httpx)")

from starlette.testclient import TestClient  # noqa: E402
from starlette.websockets import WebSocketDisconnect  # noqa: E402

from underwalk.cli.main import main  # noqa: E402
from underwalk.errors import ConfigError  # noqa: E402
from underwalk.scenario import Scenario, load_scenario  # noqa: E402
from underwalk.walking import walker_from_scenario  # noqa: E402
from underwalk.web import protocol as P  # noqa: E402
from underwalk.web.server import TuneSession, create_app  # noqa: E402


@pytest.fixture(scope="module")
def session():
    return TuneSession(load_scenario("thesis-lagrange4"))


@pytest.fixture(scope="module")
def client(session):
    with TestClient(create_app(session)) as c:
        yield c


def _run(ws, tables, seq=1):
    """Send a run; its result, with the checks that follow it in a second message merged in."""
    ws.send_text(json.dumps({"type": "run", "seq": seq, "tables": tables}))
    res = ws.receive_json()
    if res["type"] == "result":
        chk = ws.receive_json()
        assert chk["type"] == "checks" and chk["seq"] == seq
        res["checks"] = chk["checks"]
    return res


def _edited(session):
    """The loaded tables with a Phi4 knot moved, dq1 changed and pole-placement gains."""
    tb = copy.deepcopy(session.base_tables)
    tb["constraints"]["q4"]["points"][1][1] = 0.41
    tb["initial"]["dq"][0] = 1.3
    tb["control"] = {"omega": 18.5, "zeta": 0.9}
    return tb


# --------------------------------------------------------------------------- protocol


@pytest.mark.parametrize("name", ["thesis-lagrange4", "thesis-lagrange", "thesis-regression", "thesis-acrobot"])
def test_expanded_preset_simulates_bit_for_bit_like_the_preset(name):
    # the page edits explicit tables; they must rebuild the preset's functions from the same floats
    sc = load_scenario(name)
    tables = P.expand_constraints(sc.constraints(), sc.robot().coords.names)
    assert tables is not None and "preset" not in tables
    data = copy.deepcopy(sc.data)
    data["constraints"] = tables
    a = sc.run()
    b = Scenario(data, sc.source, _robot=sc.robot()).run()
    assert a.status == b.status
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.tau, b.tau)


def test_unchanged_constraints_stay_a_preset_in_the_merged_data(session):
    data = P.merge_tables(session.scenario.data, session.base_tables, expanded=session.expanded)
    assert data["constraints"] == {"preset": "lagrange4"}
    moved = _edited(session)
    data = P.merge_tables(session.scenario.data, moved, expanded=session.expanded)
    assert data["constraints"]["q4"]["points"][1] == [0.0, 0.41]


@pytest.mark.parametrize("text, words", [
    ("not json", "not valid JSON"),
    ("[1, 2]", "JSON object"),
    ('{"type": "eval", "seq": 1}', "type = \"eval\""),
    ('{"type": "run", "seq": -1}', "seq = -1"),
    ('{"type": "run", "seq": true}', "seq = true"),
    ('{"type": "run", "seq": 1, "extra": 1}', "unknown key 'extra'"),
    ('{"type": "run", "seq": 1, "tables": [1]}', "tables = list"),
    ('{"type": "run", "seq": 1, "tables": {"scenario": {"robot": "acrobot"}}}', "[scenario]"),
    ('{"type": "run", "seq": 1, "tables": {"embedding": {}}}', "unknown table [embedding]"),
    ('{"type": "run", "seq": 1, "tables": {"control": 5}}', "control = 5"),
    ('{"type": "run", "seq": 1, "tables": {"control": {"gain": NaN}}}', "NaN"),
    ('{"type": "run", "seq": 1, "tables": {"control": {"gain": Infinity}}}', "Infinity"),
    ('{"type": "run", "seq": 1, "tables": {"control": {"gain": ' + "9" * 5000 + "}}}", "not valid JSON"),
    ("[" * 150_000 + "]" * 150_000, "above the bound"),
    ('{"a":' * 20_000 + "1" + "}" * 20_000, "nested too deeply"),
    (b"\xff\xfe", "not UTF-8"),
])
def test_malformed_messages_are_rejected_with_a_message(text, words):
    with pytest.raises(ConfigError) as err:
        P.parse_message(text)
    assert words in str(err.value)
    assert str(err.value).startswith("page:")


def test_values_from_the_page_are_judged_like_a_file(session):
    base = session.scenario.data
    for tables, words in (({"control": {"gain": -5}}, "page: control.gain = -5"),
                          ({"control": {"gain": 100, "omega": 20}}, "control.omega conflicts with control.gain"),
                          ({"initial": {"q": [0.0], "dq": "fast"}}, "page: initial.dq"),
                          ({"stop": {"strike_distance": "abc"}}, "page: stop.strike_distance"),
                          ({"walk": {"steps": 0}}, "page: walk.steps")):
        with pytest.raises(ConfigError, match=None) as err:
            P.merge_tables(base, tables)
        assert words in str(err.value), str(err.value)
    bad = copy.deepcopy(session.base_tables)
    bad["constraints"]["q2"]["points"][2][0] = -0.5          # knots out of order
    with pytest.raises(ConfigError) as err:
        session.evaluate(bad)
    assert "unsorted" in str(err.value) and str(err.value).startswith("page: constraints")


# --------------------------------------------------------------------------- server


def test_page_and_static_files_are_served_with_no_outside_address(client):
    r = client.get("/")
    assert r.status_code == 200 and "/static/app.js" in r.text
    for name in ("app.js", "style.css"):
        s = client.get(f"/static/{name}")
        assert s.status_code == 200 and len(s.text) > 1000
        # everything the page needs comes from this server: no CDN, no outside address
        assert "http://" not in s.text and "https://" not in s.text
    assert "http://" not in r.text and "https://" not in r.text


def test_run_matches_the_scenario_run_and_the_server_survives_bad_messages(client, session):
    ref = load_scenario("thesis-lagrange4").run().summary()
    with client.websocket_connect("/ws") as ws:
        hello = ws.receive_json()
        assert hello["type"] == "hello" and hello["editable_constraints"] and hello["names"][0] == "q1"
        res = _run(ws, hello["tables"], seq=3)
        assert res["type"] == "result" and res["seq"] == 3
        assert res["run"]["status"] == ref["status"] == "foot_strike"
        for key in ("t_end", "step_length", "effort", "min_clearance"):
            assert res["run"]["summary"][key] == ref[key]           # same code path: exactly equal
        assert res["checks"]["ok"] and len(res["constraints"]["items"]) == 3
        for bad in ("{", "[]", json.dumps({"type": "run", "seq": 4, "tables": {"control": {"gain": -1}}}),
                    "x" * (P.MAX_MESSAGE_BYTES + 1)):
            ws.send_text(bad)
            err = ws.receive_json()
            assert err["type"] == "error" and err["message"].startswith("page:"), err
        ws.send_bytes(b"\x00\x01")
        assert ws.receive_json()["type"] == "error"
        again = _run(ws, {}, seq=9)                               # still up, still right
        assert again["type"] == "result" and again["run"]["summary"]["t_end"] == ref["t_end"]


def test_moving_a_knot_changes_the_run_and_the_checks(client, session):
    tb = copy.deepcopy(session.base_tables)
    tb["constraints"]["q4"]["points"][1][1] = 0.0          # no swing-knee flexion in mid-step: the foot scuffs
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        res = _run(ws, tb)
    assert res["run"]["status"] == "scuff"
    assert not res["checks"]["ok"] and any("below the ground" in p for p in res["checks"]["problems"])
    assert any(b["before_strike"] for b in res["checks"]["below"])
    q4 = next(i for i in res["constraints"]["items"] if i["coord"] == "q4")
    assert q4["points"][1] == [0.0, 0.0] and q4["drag"] == "xy"


def test_saved_toml_reproduces_the_shown_numbers_with_underwalk_simulate(client, session, tmp_path, capsys):
    tb = _edited(session)
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        res = _run(ws, tb, seq=1)
        ws.send_text(json.dumps({"type": "save", "seq": 2, "tables": tb}))
        saved = ws.receive_json()
    assert saved["type"] == "saved" and saved["filename"].endswith(".toml")
    path = tmp_path / saved["filename"]
    path.write_text(saved["toml"])
    assert main(["simulate", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    shown = res["run"]["summary"]
    assert out["status"] == shown["status"]
    for key in ("t_end", "step_length", "effort", "min_clearance", "misalignment_max", "peak_torque", "final_error"):
        assert out[key] == shown[key], key                      # the same floats, not merely close
    assert load_scenario(path).data["control"] == {"omega": 18.5, "zeta": 0.9}


def test_walking_several_steps_uses_the_walker(client, session):
    tb = copy.deepcopy(session.base_tables)
    tb["walk"] = {"steps": 3, "check_stance": False}
    with client.websocket_connect("/ws") as ws:
        ws.receive_json()
        res = _run(ws, tb)
    sc = session.scenario_of(tb)
    ref = walker_from_scenario(sc).run().summary()
    run = res["run"]
    assert run["kind"] == "walk" and run["steps"] == 3
    assert run["summary"]["status"] == ref["status"] and run["summary"]["steps_completed"] == ref["steps_completed"]
    assert run["summary"]["distance"] == ref["distance"]
    assert len(run["error"]) == 3 and len(run["t"]) == len(run["height"])


def test_a_newer_input_supersedes_the_one_waiting(session):
    gate = threading.Event()
    pool = ThreadPoolExecutor(max_workers=1)
    pool.submit(gate.wait, 30)                   # keep the worker busy until the inputs are all in
    with TestClient(create_app(session, executor=pool)) as c, c.websocket_connect("/ws") as ws:
        ws.receive_json()
        for seq in range(1, 6):
            ws.send_text(json.dumps({"type": "run", "seq": seq, "tables": {"initial": {
                "q": [-0.1213, 3.5612, -0.1812, 0.2188], "dq": [1.0 + 0.1 * seq, -7.9128, 4.8934, 4.8934]}}}))
        ws.send_text(json.dumps({"type": "save", "seq": 6, "tables": {}}))
        assert ws.receive_json()["type"] == "saved"       # every run message has been read by now
        gate.set()
        first, last, checks = ws.receive_json(), ws.receive_json(), ws.receive_json()
    pool.shutdown()
    # run 1 was already handed to the worker; 2, 3, 4 were each replaced while waiting; 5 ran;
    # the checks of run 1 were skipped (5 was waiting), those of run 5 follow it
    assert (first["type"], first["seq"], last["type"], last["seq"]) == ("result", 1, "result", 5)
    assert (checks["type"], checks["seq"]) == ("checks", 5) and checks["checks"]["ok"]
    assert last["superseded"] == 3
    assert last["run"]["summary"]["events"][0]["dq"]["q1"] != first["run"]["summary"]["events"][0]["dq"]["q1"]


def test_websocket_from_another_site_is_refused(client):
    with pytest.raises(WebSocketDisconnect), client.websocket_connect("/ws", headers={"origin": "http://evil.example"}) as ws:
        ws.receive_json()
    with client.websocket_connect("/ws", headers={"origin": "http://testserver"}) as ws:
        assert ws.receive_json()["type"] == "hello"


def test_passive_scenario_walks_and_has_no_constraints():
    s = TuneSession(load_scenario("compass-gait"))
    assert not s.hello()["editable_constraints"]
    tb = {"walk": {"steps": 2}}
    res = s.evaluate(tb)
    ref = walker_from_scenario(s.scenario_of(tb)).run().summary()
    assert res["run"]["summary"]["distance"] == ref["distance"] and res["checks"] is None


def test_cli_rejects_bad_port_and_the_embedding(capsys):
    assert main(["tune", "thesis-lagrange4", "--port", "70000"]) == 2
    assert "--port = 70000" in capsys.readouterr().err
    assert main(["tune", "thesis-embedding", "--port", "0"]) == 2
    assert "method = 'embedding'" in capsys.readouterr().err


def test_realloop_fields_walk_and_the_saved_file_walks_the_same(session, tmp_path, capsys):
    with pytest.raises(ConfigError) as err:
        session.evaluate({"realloop": {"rate": 5.0}})        # a 5 s sample period: above the bound
    assert str(err.value).startswith("page: realloop.rate")
    tb = copy.deepcopy(session.base_tables)
    tb["realloop"] = {"rate": 1e-3, "max_torque": 12.0}
    tb["walk"] = {"check_stance": False}
    res = session.evaluate(tb)
    assert res["run"]["kind"] == "walk" and res["run"]["steps"] == 1     # [realloop] runs on the walker
    saved = session.save(tb)
    assert "underwalk walk" in saved["toml"].splitlines()[1]
    path = tmp_path / saved["filename"]
    path.write_text(saved["toml"])
    assert load_scenario(path).data["walk"]["steps"] == 1                 # said in the file: the walker's default is 10
    assert main(["walk", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    shown = res["run"]["summary"]
    assert out["status"] == shown["status"] and out["steps_completed"] == shown["steps_completed"]
    assert [s["duration"] for s in out["steps"]] == [s["duration"] for s in shown["steps"]]
    assert [s["peak_torque"] for s in out["steps"]] == [s["peak_torque"] for s in shown["steps"]]


def test_real_server_bounds_frames_and_stays_up():
    """`underwalk tune` as a process: a frame over the transport bound closes that connection only."""
    import selectors
    import subprocess
    import sys
    import time

    ws_client = pytest.importorskip("websockets.sync.client", reason="the websockets package (tune extra)")
    from underwalk.web.server import TRANSPORT_MAX_BYTES

    proc = subprocess.Popen([sys.executable, "-m", "underwalk", "tune", "thesis-lagrange4", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        url, deadline = None, time.monotonic() + 600        # a cold code cache compiles the model first
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            if sel.select(timeout=1.0):
                line = proc.stdout.readline()
                if " at http://" in line:
                    url = line.split(" at ", 1)[1].split()[0]
        assert url is not None, "underwalk tune did not print its address"
        ws_url = url.replace("http://", "ws://") + "ws"
        with ws_client.connect(ws_url, max_size=None) as ws:
            assert json.loads(ws.recv(timeout=30))["type"] == "hello"
            ws.send("y" * (P.MAX_MESSAGE_BYTES + 10))            # over the protocol's bound: an error message
            assert json.loads(ws.recv(timeout=30))["type"] == "error"
            ws.send("z" * (TRANSPORT_MAX_BYTES + 10))            # over the transport's bound: closed (1009)
            from websockets.exceptions import ConnectionClosed

            with pytest.raises(ConnectionClosed) as closed:
                ws.recv(timeout=30)
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1009     # "message too big"
        with ws_client.connect(ws_url) as ws:                     # the server is still up
            assert json.loads(ws.recv(timeout=30))["type"] == "hello"
            ws.send(json.dumps({"type": "run", "seq": 1, "tables": {}}))
            assert json.loads(ws.recv(timeout=60))["run"]["status"] == "foot_strike"
    finally:
        proc.terminate()
        proc.wait(timeout=20)
