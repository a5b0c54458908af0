"""The web app's library (web/): the commands the server accepts, the preference slider's weights,
the page state and the camera overlays (issue 16).  The server and the page run against the real
graph in tests/test_web_app.py."""

import json
import math

import numpy as np
import pytest
from bite_transfer_bringup import web_app_params as wp
from bite_transfer_bringup.web.commands import (
    MAX_BITES,
    PREFERENCE_STOPS,
    CommandError,
    parse_command,
    preference_label,
    preference_weights,
)
from bite_transfer_bringup.web.state import PageState, food_overlay, mouth_overlay, project
from bite_transfer_core.frames import DEFAULT_T_BASE_CAMERA, DEFAULT_T_BASE_MOUTH
from bite_transfer_core.parameters import defaults

K = np.array([[307.5, 0.0, 159.5], [0.0, 307.5, 119.5], [0.0, 0.0, 1.0]])


def test_valid_commands():
    c = parse_command({"type": "start", "method": "comfort", "max_bites": 3, "preference": 0.0})
    assert (c.type, c.method, c.max_bites, c.weights) == ("start", "comfort", 3, PREFERENCE_STOPS[0][2])
    assert parse_command({"type": "next_bite"}).max_bites == 1
    assert parse_command({"type": "start"}).food == ""  # the food on the fork as it is
    assert parse_command({"type": "start", "food": "strawberry"}).food == "strawberry"
    assert parse_command({"type": "stop"}).type == "stop"
    assert parse_command({"type": "reset"}).type == "reset"


@pytest.mark.parametrize("obj, field", [
    ([1, 2], "command"), ({"type": "publish", "topic": "/cmd_twist"}, "type"), ({}, "type"),
    ({"type": "stop", "speed": 1.0}, "speed"), ({"type": "start", "method": "teleport"}, "method"),
    ({"type": "start", "max_bites": 0}, "max_bites"), ({"type": "start", "max_bites": MAX_BITES + 1}, "max_bites"),
    ({"type": "start", "max_bites": 2.5}, "max_bites"), ({"type": "start", "max_bites": True}, "max_bites"),
    ({"type": "start", "preference": 1.5}, "preference"), ({"type": "start", "preference": math.nan}, "preference"),
    ({"type": "start", "preference": "high"}, "preference"), ({"type": "next_bite", "max_bites": 3}, "max_bites"),
    ({"type": "start", "food": "pizza"}, "food"), ({"type": "start", "food": ["carrot"]}, "food"),
    ({"type": "next_bite", "food": "carrot"}, "food"),
])
def test_bad_commands_are_refused_naming_the_field(obj, field):
    with pytest.raises(CommandError, match=field):
        parse_command(obj)


def test_the_preference_slider_runs_through_table_iii_s_regimes():
    for p, _, w in PREFERENCE_STOPS:
        assert preference_weights(p) == pytest.approx(w)
    ws = np.array([preference_weights(p) for p in np.linspace(0.0, 1.0, 21)])
    assert np.all(np.diff(ws[:, 0]) > 0) and np.all(np.diff(ws[:, 1]) < 0)  # more efficiency, less comfort
    assert preference_label(0.45) == "comfort + efficiency (Table II)" and preference_label(0.9) == "high efficiency"


def test_a_point_projects_where_the_pinhole_puts_it():
    p = DEFAULT_T_BASE_CAMERA[:3, 3] + DEFAULT_T_BASE_CAMERA[:3, 2] * 0.5 + DEFAULT_T_BASE_CAMERA[:3, 0] * 0.1
    uv = project(p, K, DEFAULT_T_BASE_CAMERA)[0]
    assert uv == pytest.approx([159.5 + 307.5 * 0.1 / 0.5, 119.5], abs=1e-6)
    behind = DEFAULT_T_BASE_CAMERA[:3, 3] - DEFAULT_T_BASE_CAMERA[:3, 2]
    assert np.all(np.isnan(project(behind, K, DEFAULT_T_BASE_CAMERA)))


def test_the_default_mouth_and_a_food_fall_on_the_default_camera_s_image():
    m = mouth_overlay(DEFAULT_T_BASE_MOUTH, 0.055, 0.045, K, DEFAULT_T_BASE_CAMERA)
    assert m is not None and 0 < m["u"] < 320 and 0 < m["v"] < 240 and 2 < m["rx"] < 80 and 2 < m["ry"] < 80
    cube = DEFAULT_T_BASE_MOUTH[:3, 3] + DEFAULT_T_BASE_MOUTH[:3, 2] * 0.1 + np.array(
        [[x, y, z] for x in (-0.01, 0.01) for y in (-0.01, 0.01) for z in (-0.01, 0.01)])
    f = food_overlay(cube, K, DEFAULT_T_BASE_CAMERA)
    assert f is not None and f["u0"] < f["u1"] and f["v0"] < f["v1"]


def test_the_snapshot_is_json_and_keeps_10_s_of_force():
    s = PageState(0.25, 3.0, force_window=10.0)
    for k in range(1500):
        s.add_force(k * 0.01, 0.1 + 0.001 * k)
    s.add_force(15.0, math.nan)  # (dropped)
    s.set_feedback("execute", "to the mouth", 1, 12.5e-6)
    s.set_plan("ce", 0.05, 0.4, 0.3, 1.8, 0.2)
    s.set_watchdog("FAULT", "ESTOP: e-stop requested", 14.0)
    snap = s.snapshot(now=15.0)
    json.dumps(snap, allow_nan=False)
    assert min(snap["force"]["t"]) >= -10.0 - 1e-9 and max(snap["force"]["t"]) <= 0.0
    assert snap["feed"]["active"] and snap["feed"]["remaining_cm3"] == 12.5 and snap["feed"]["initial_cm3"] == 12.5
    assert snap["watchdog"] == {"level": "FAULT", "message": "ESTOP: e-stop requested", "age": 1.0}
    assert snap["plan"]["comfort"] == 0.05 and snap["camera"] is None
    s.set_feedback("back_out", "", 1, 6e-6)
    assert s.snapshot()["feed"]["bites"] == 1
    assert s.snapshot()["food_choice"] is False
    s.set_food_choice(True)
    assert s.snapshot()["food_choice"] is True


def test_a_feedback_after_its_goals_result_is_dropped():
    s = PageState(0.25, 3.0)
    s.start_feed()
    s.set_feedback("execute", "to the mouth", 1, 12.5e-6, goal=b"a" * 16)
    s.set_result("CANCELED", "canceled during execute; the back-out failed", 0, 12.5e-6, 12.5e-6, goal=b"a" * 16)
    s.set_feedback("back_out", "canceled: backing out", 1, 12.5e-6, goal=b"a" * 16)  # (late)
    assert not s.snapshot()["feed"]["active"]
    s.start_feed()
    s.set_feedback("perceive", "", 0, 12.5e-6, goal=b"b" * 16)  # the next goal's is kept
    assert s.snapshot()["feed"]["active"] and s.snapshot()["feed"]["stage"] == "perceive"


def test_a_page_gone_stops_the_feed_it_started_and_no_later_one():
    """The CI run of 84b457d: a page closed at the end of one try was seen gone as the next page's feed
    started, before that page was its owner, and the new feed was cancelled in its first perception."""
    from bite_transfer_bringup.web.server import FeedOwner

    state, owner, old, new = PageState(0.25, 3.0), FeedOwner(), object(), object()
    owner.started(old, state.start_feed())
    state.set_result("CANCELED", "canceled during plan", 0, 1e-5, 1e-5)  # the old page's feed ended
    state.start_feed()  # the new page's start: the feed runs, its owner not said yet
    assert not owner.gone(old, *state.feed_now())  # the old page's close, seen late: the new feed goes on
    owner.started(new, state.feed_now()[0])
    assert not owner.gone(object(), *state.feed_now())  # a page that only watched
    assert owner.gone(new, *state.feed_now())  # its own page gone: stop
    assert not owner.gone(new, *state.feed_now())  # (once)
    owner.started(new, state.start_feed())
    state.set_result("SUCCEEDED", "food gone", 2, 0.0, 1e-5)
    assert not owner.gone(new, *state.feed_now())  # its feed is over: nothing to stop


@pytest.mark.parametrize("host, ok", [("127.0.0.1", True), ("localhost", True), ("::1", True),
                                      ("0.0.0.0", False), ("192.168.1.5", False)])
def test_loopback_is_told_apart(host, ok):
    assert wp.loopback(host) is ok


def test_the_parameters_have_physical_bounds():
    from bite_transfer_core.parameters import check

    assert defaults(wp.SCHEMA)["host"] == "127.0.0.1" and defaults(wp.SCHEMA)["port"] == 8080
    for name, bad in (("port", 70000), ("update_rate", 0.0), ("token", "a b"), ("host", ""), ("camera_rate", 100.0),
                      ("food_service", "sim/set_food"), ("food_service", "/sim/set food")):
        assert check(wp.SCHEMA, name, bad) is not None, name
    assert check(wp.SCHEMA, "port", 0) is None and check(wp.SCHEMA, "food_service", "") is None


def test_the_shipped_config_is_the_schema_s():
    import os

    from ament_index_python.packages import get_package_share_directory

    shipped = open(os.path.join(get_package_share_directory("bite_transfer_bringup"), "config", "web_app.yaml")).read()
    assert shipped == wp.config_yaml()


def test_the_server_s_thread_alone_runs_at_its_priority():
    """server_priority puts the thread that reads the page's commands under SCHED_FIFO (where this user may:
    root or CAP_SYS_NICE), not the process; the server serves meanwhile."""
    import os
    import urllib.request

    from bite_transfer_bringup.web.server import ServerConfig, WebServer

    said: list[str] = []
    server = WebServer(PageState(0.25, 3.0), None, ServerConfig(port=0, priority=7), log=said.append)
    port = server.start()
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=10) as r:
            assert json.load(r)["watchdog"]["level"] == "UNKNOWN"
        assert len(said) == 1 and said[0].startswith("the server's thread: "), said
        tid = server._thread.native_id
        if said[0].endswith("SCHED_FIFO 7"):
            assert os.sched_getscheduler(tid) == os.SCHED_FIFO and os.sched_getparam(tid).sched_priority == 7
        else:  # (no permission: it says what it got instead)
            assert os.sched_getscheduler(tid) == os.SCHED_OTHER
        assert os.sched_getscheduler(0) == os.SCHED_OTHER  # (the process's other threads keep their policy)
    finally:
        server.stop()


def test_a_browser_that_stops_answering_the_pings_counts_as_gone():
    """disconnect_timeout: the server pings every socket (PING_INTERVAL) and closes one whose peer leaves a ping
    unanswered that long, as if it had closed (a phone off the network closes nothing); a client that answers
    stays.  The silent peer is a raw TCP socket that did the WebSocket handshake and then reads nothing."""
    import base64
    import socket
    import time

    import websockets.sync.client as wsc
    from bite_transfer_bringup.web.server import PING_INTERVAL, ServerConfig, WebServer

    said: list[str] = []
    server = WebServer(PageState(0.25, 3.0), None, ServerConfig(port=0, disconnect_timeout=0.5), log=said.append)
    port = server.start()
    try:
        with wsc.connect(f"ws://127.0.0.1:{port}/ws", open_timeout=10) as ws:  # answers the pings (its own thread)
            end, states, got = time.monotonic() + 2.0, 0, 0
            while time.monotonic() < end:
                states += json.loads(ws.recv(timeout=5.0))["type"] == "state"
                got += 1
                ws.send(json.dumps({"type": "ack", "n": got}))  # (as the page's script does)
            assert states >= 15 and not said, (states, said)  # (10 states a second)
        with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
            key = base64.b64encode(b"0123456789abcdef").decode()
            raw.sendall((f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                         f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
                        .encode())
            head = b""
            while b"\r\n\r\n" not in head:
                head += raw.recv(1024)
            assert head.startswith(b"HTTP/1.1 101"), head[:200]
            t0 = time.monotonic()
            time.sleep(PING_INTERVAL + 0.5 + 1.0)  # silent: a ping, then its deadline
            raw.settimeout(5.0)
            data = b""
            while chunk := raw.recv(65536):  # the states sent meanwhile, then the close frame and the end
                data += chunk
            gone = time.monotonic() - t0
            assert gone < 4.0 and b"keepalive ping timeout" in data, (gone, data[-100:])
        end = time.monotonic() + 5.0
        while not said and time.monotonic() < end:
            time.sleep(0.05)
        assert len(said) == 1 and said[0].startswith("a page's socket ended without a close from its browser"), said
        assert "a ping unanswered for 0.5 s" in said[0]
    finally:
        server.stop()


def test_a_page_that_does_not_take_its_messages_is_sent_no_backlog():
    """MAX_IN_FLIGHT: the stream waits while that many states and frames wait for the page's acknowledgement (a
    starved renderer), so the browser's network service reads on and answers the pings, and the page gets the
    newest state when it catches up; bad acknowledgements are ignored without a reply."""
    import time

    import websockets.sync.client as wsc
    from bite_transfer_bringup.web.server import MAX_IN_FLIGHT, ServerConfig, WebServer

    said: list[str] = []
    state = PageState(0.25, 3.0)
    server = WebServer(state, None, ServerConfig(port=0, disconnect_timeout=1.0), log=said.append)
    port = server.start()
    try:
        with wsc.connect(f"ws://127.0.0.1:{port}/ws", open_timeout=10) as ws:
            time.sleep(2.0)  # (20 states' time, none acknowledged)
            first = []
            while True:
                try:
                    first.append(json.loads(ws.recv(timeout=0.5)))
                except TimeoutError:
                    break
            assert len(first) == MAX_IN_FLIGHT and all(m["type"] == "state" for m in first), len(first)
            for bad in ({"type": "ack", "n": 10**6}, {"type": "ack", "n": -1}, {"type": "ack", "n": True},
                        {"type": "ack", "n": 1.5}, {"type": "ack", "n": 2, "x": 0}):
                ws.send(json.dumps(bad))
            replies = [json.loads(ws.recv(timeout=5.0))]  # the last one is no ack: a command, refused
            assert replies[0]["type"] == "reply" and not replies[0]["ok"], replies
            state.event("caught up")
            ws.send(json.dumps({"type": "ack", "n": MAX_IN_FLIGHT + 1}))  # (the states and the reply)
            late = json.loads(ws.recv(timeout=5.0))
            assert late["type"] == "state" and late["events"][-1]["text"] == "caught up"  # the newest, no backlog
            assert not said, said  # (the pings were answered all along: not gone)
    finally:
        server.stop()
