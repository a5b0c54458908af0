"""The web app in a real browser (issue 16): Playwright drives Debian's headless Chromium against
the feeding graph (fake_hardware, perception, planner, control, coordinator and web_app as
separate processes over DDS).

* The page loads; the camera image updates with the mouth drawn on it; the watchdog's state
  shows; the page updates twice a second or more; axe-core (vendored, tests/vendor) finds no serious or
  critical violation; the STOP button is the first control reached by the keyboard.
* "Start feeding" with a carrot chosen puts a whole carrot on the fork and leads to a bite (the bite
  count rises) with the plan's costs and the force plot drawn; STOP during the next transfer stops
  the arm: the first zero twist on /cmd_twist within 200 ms of the press, nothing but zeros after;
  the watchdog's ESTOP shows, and "Reset after a fault" clears it.
* A browser that closes mid-transfer stops the arm (stop_on_disconnect).
* A web_app with a token refuses a page, the API and a socket without it; bad commands are refused
  naming the field; a socket from a foreign origin is refused.

Screenshots of each state go to the test's folder (one is in docs/results/web_app.png).
"""

from __future__ import annotations

import json
import math
import os
import re
import resource
import signal
import socket
import threading
import time
import urllib.error
import urllib.request
from collections import deque

import numpy as np
import psutil
import pytest
from bite_transfer_bringup import web_app_params
from bite_transfer_bringup.web.server import PING_INTERVAL
from bite_transfer_core.parameters import defaults
from rosproc import ROOT, host_stall, process

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

# The tests on the graph are marked web_app: part of `make test`, alone with `make test-web` (left out until
# session 20: the server read a STOP up to 1.5 s late on two loaded cores; its thread is under SCHED_FIFO since).
# (their timeout covers the graph's start in the first one's setup: 70-180 s on two contended cores)
web_app = pytest.mark.web_app
long_timeout = pytest.mark.timeout(1200)
AXE_TIMEOUT = 120.0  # [s] axe-core's run on a page redrawn 10 times a second by a starved renderer
DOMAIN = 1 + (int(os.environ.get("ROS_DOMAIN_ID", "0")) + 70) % 101
CHROMIUM = "/usr/lib/chromium/chromium"
# The browser stands in for the person's phone or tablet, which has its own CPU: here it shares two cores with a
# simulated arm, camera and 500 Hz loops (SCHED_FIFO) and the perception, so it runs at the web_app's own
# niceness (feeding_graph.yaml), not behind every node of the graph (nice needs root; without it, nice 0).
BROWSER_NICE = -10
# SCHED_FIFO of Chromium's network service, every thread of it: it answers the server's WebSocket pings and stands
# for the network stack of the person's own phone or tablet, which the graph's real-time threads do not starve.
# At nice -10 beside them on these two cores it left a ping unanswered for 2 s during a calibration (the arm's
# motion, the camera and the loops saturating both cores; the watchdog took 947 ms to answer the stop) and the
# web_app took the page for gone (the CI run of 84b457d, and again here).  Above the sensors and the loops
# (35-45), below the web server's thread (50); RLIMIT_RTTIME ends one that spins instead of letting it starve the
# machine.
NETWORK_PRIORITY = 46
AXE = os.path.join(ROOT, "tests", "vendor", "axe-core", "axe.min.js")
BITE_TIMEOUT = 360.0  # [s] a bite from the page on two loaded cores (perceive, plan, execute, bite, back out)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class TwistLog:
    """(stamp [s, the wall clock the admittance stamps with], |v| [m/s]) of every /cmd_twist, from this
    process's own node: the bytes taken from the reader's history 20 times a second (core ros/polling,
    ros/cdr: a Python callback per message at 500 Hz fell 1.5 s behind next to the browser's driver)."""

    def __init__(self, rclpy):
        from bite_transfer_core.ros.polling import PolledSubscription
        from bite_transfer_core.ros.qos import best_effort
        from geometry_msgs.msg import TwistStamped
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        self.node = rclpy.create_node("web_app_test")
        self.log: deque = deque(maxlen=50000)
        self.arrived: deque = deque(maxlen=50000)  # (this process's wall clock at the drain, speed)
        self._sub = PolledSubscription(self.node, TwistStamped, "/cmd_twist", best_effort(1000), raw=True)
        self.node.create_timer(0.05, self._drain)
        self._reset = self.node.create_client(Trigger, "/sim/reset")
        from bite_transfer_msgs.action import Feed

        self.stage = ""  # the coordinator's stage, from its /feed feedback (the page's may lag by seconds)
        self.node.create_subscription(Feed.Impl.FeedbackMessage, "/feed/_action/feedback", self._on_feedback, 10)
        self._trigger = Trigger.Request
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        from bite_transfer_core.ros.cdr import decode_stamped6

        now = time.time()
        for data in self._sub.take_all():
            try:
                sec, nsec, _, v = decode_stamped6(data)
            except ValueError:
                continue
            speed = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
            self.log.append((sec + nsec * 1e-9, speed))
            self.arrived.append((now, speed))

    def sim_reset(self) -> None:
        """The fake hardware afresh (/sim/reset: the arm home, the food whole): after a feed a stall
        aborted, the arm stopped where it was, perhaps at the lips (the next plan's start then
        collides with the face)."""
        assert self._reset.wait_for_service(timeout_sec=10.0)
        done = threading.Event()
        self._reset.call_async(self._trigger()).add_done_callback(lambda _f: done.set())
        assert done.wait(10.0), "no answer from /sim/reset"
        time.sleep(1.0)

    def _on_feedback(self, msg) -> None:
        self.stage = msg.feedback.stage

    def since(self, t: float) -> list[tuple[float, float]]:
        return [x for x in list(self.log) if x[0] >= t]

    def moving(self, within: float = 0.3, speed: float = 0.003) -> bool:
        return any(v > speed for _, v in self.since(time.time() - within))

    def moving_for(self, speed: float = 0.003, gap: float = 0.2, by_arrival: bool = False) -> float:
        """[s] how long the arm has been moving (twists above ``speed`` with no pause over ``gap``); 0 when
        it is not moving now.  By the twists' stamps, or (``by_arrival``) by when this process took them."""
        since = time.time() - 30.0
        log = [x for x in list(self.arrived) if x[0] >= since] if by_arrival else self.since(since)
        runs = [t for t, v in sorted(log) if v > speed]
        if not runs or time.time() - runs[-1] > gap:
            return 0.0
        k = len(runs) - 1
        while k > 0 and runs[k] - runs[k - 1] <= gap:
            k -= 1
        return runs[-1] - runs[k]

    def close(self) -> None:
        self.executor.shutdown()
        self._thread.join(timeout=5.0)
        self.node.destroy_node()


@pytest.fixture(scope="module")
def web_graph(tmp_path_factory):
    """The feeding graph with the web app on a free port (passive perception, the head still),
    a /cmd_twist log, and a headless Chromium."""
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f"no Chromium at {CHROMIUM}: `make setup` installs Debian's chromium")
    saved = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(DOMAIN)
    import rclpy
    from bite_transfer_bringup.supervisor import Graph
    from playwright.sync_api import sync_playwright

    port = free_port()
    overrides = {"web_app": {"port": port},
                 "fake_hardware": {"head_motion_amplitude": [0.0, 0.0, 0.0], "head_motion_period": 0.0},
                 "food_perception": {"active": False, "passive_window": 1.5}}
    shots = tmp_path_factory.mktemp("web_app_screens")
    logs = tmp_path_factory.mktemp("web_app_logs")
    graph = Graph(None, overrides=overrides, log_dir=str(logs))  # (the nodes end with this process however it ends)
    rclpy.init()
    twists = pw = browser = None
    try:
        graph.start()
        graph.wait_ready()
        twists = TwistLog(rclpy)
        pw = sync_playwright().start()
        wrapper = tmp_path_factory.mktemp("chromium") / "chromium"  # (its processes inherit the niceness)
        wrapper.write_text(f'#!/bin/sh\nexec nice -n {BROWSER_NICE} {CHROMIUM} "$@"\n')
        wrapper.chmod(0o755)
        browser = pw.chromium.launch(executable_path=str(wrapper), headless=True, args=["--no-sandbox"])
        yield {"graph": graph, "url": f"http://127.0.0.1:{port}/", "twists": twists, "browser": browser,
               "shots": shots, "logs": logs}
    finally:
        if browser is not None:
            browser.close()
        if pw is not None:
            pw.stop()
        if twists is not None:
            twists.close()
        rclpy.try_shutdown()
        graph.stop()
        print(f"web_app screenshots: {shots}")
        if saved is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = saved


def network_services() -> list:
    """Chromium's network service processes among this test's children (a zombie or a process that ended while
    they were listed is none: psutil raised on one once, failing three tests)."""
    found = []
    for p in psutil.Process().children(recursive=True):
        try:
            if "network.mojom.NetworkService" in " ".join(p.cmdline()):
                found.append(p)
        except psutil.Error:
            pass
    return found


def network_service_realtime(priority: int = NETWORK_PRIORITY) -> list[int]:
    """Chromium's network service processes (children of this test) under SCHED_FIFO ``priority``, all their
    threads, RLIMIT_RTTIME 1 s soft (SIGXCPU, which ends it) and 2 s hard: their pids."""
    pids = [p.pid for p in network_services()]
    for pid in pids:
        try:
            resource.prlimit(pid, resource.RLIMIT_RTTIME, (1_000_000, 2_000_000))
            tids = os.listdir(f"/proc/{pid}/task")
        except (ProcessLookupError, FileNotFoundError):  # (it ended: Chromium starts another)
            continue
        for tid in tids:
            try:
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:  # (a thread that ended)
                pass
    return pids


def open_page(env, width: int = 1000, height: int = 1000):
    # (bypass_csp: axe-core is injected as a script tag, which the page's own CSP forbids)
    ctx = env["browser"].new_context(viewport={"width": width, "height": height}, bypass_csp=True)
    page = ctx.new_page()
    console: list[str] = []
    page.on("console", lambda m: console.append(m.text))
    page.goto(env["url"])
    assert network_service_realtime(), "no network service process of Chromium's"  # (its new threads too)
    end = time.monotonic() + 60.0
    while not page.evaluate("() => !!(window.bite && window.bite.states > 0)"):
        if time.monotonic() > end:
            raise AssertionError(f"no state on the page within 60 s: connection "
                                 f"{page.inner_text('#connection')!r}, console {console[-5:]}")
        time.sleep(0.1)
    return ctx, page


def state(page) -> dict:
    return page.evaluate("() => window.bite.lastState")


def wait_state(page, predicate, timeout: float, what: str) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        s = state(page)
        if s is not None and predicate(s):
            return s
        time.sleep(0.1)
    raise AssertionError(f"{what}: not within {timeout:g} s; last state {json.dumps(state(page))[:1500]}")


def shot(page, path) -> None:
    """A screenshot of the page's viewport; on a loaded machine Chromium may not paint one in time, and
    the picture is not what is tested: then it says so and goes on."""
    try:
        page.screenshot(path=str(path), timeout=60000)
    except Exception as exc:  # (playwright's TimeoutError)
        print(f"screenshot {path}: not taken: {str(exc).splitlines()[0]}")


def canvas_pixels(page, canvas: str) -> np.ndarray:
    data = page.evaluate(f"""() => {{ const c = document.getElementById("{canvas}");
        return Array.from(c.getContext("2d").getImageData(0, 0, c.width, c.height).data); }}""")
    w, h = page.evaluate(f"() => {{ const c = document.getElementById('{canvas}'); return [c.width, c.height]; }}")
    return np.array(data, np.uint8).reshape(h, w, 4)


@web_app
@long_timeout
def test_the_page_shows_the_camera_and_the_watchdog_and_passes_axe(web_graph):
    ctx, page = open_page(web_graph)
    try:
        wait_state(page, lambda s: s["camera"] is not None and s["watchdog"]["level"] != "UNKNOWN", 30.0,
                   "a camera frame and a watchdog status")
        t0, n0, f0 = time.monotonic(), page.evaluate("window.bite.states"), page.evaluate("window.bite.frames")
        time.sleep(4.0)
        dt = time.monotonic() - t0
        rate = (page.evaluate("window.bite.states") - n0) / dt
        fps = (page.evaluate("window.bite.frames") - f0) / dt
        print(f"page updates: {rate:.1f} states/s, {fps:.1f} camera frames/s")
        assert rate >= 2.0 and fps >= 0.5  # (live; the figures go in the note: 10/s and 5/s is the aim)
        s = wait_state(page, lambda s: s["camera"].get("mouth") is not None, 20.0, "the mouth on the image")
        rgb = canvas_pixels(page, "camera")[:, :, :3]
        assert rgb.mean() > 30  # an image, not the black canvas
        m = s["camera"]["mouth"]
        u, v = int(round(m["u"] + m["rx"])), int(round(m["v"]))
        near = rgb[max(v - 3, 0):v + 4, max(u - 3, 0):u + 4].reshape(-1, 3)
        assert np.any((near[:, 1] > 180) & (near[:, 0] < 80)), "the mouth's green ellipse is not drawn"
        assert page.inner_text("#watchdog-level") in ("OK", "WARN", "FAULT")
        page.keyboard.press("Tab")
        assert page.evaluate("document.activeElement.id") == "stop"
        page.add_script_tag(path=AXE)
        print("axe-core: running")
        res = page.evaluate(f"""() => Promise.race([axe.run(document, {{resultTypes: ['violations']}}),
            new Promise((_, no) => setTimeout(() => no(new Error("axe-core: no result in {AXE_TIMEOUT:g} s")),
                                             {AXE_TIMEOUT * 1e3:.0f}))])""")
        bad = [(v["impact"], v["id"], v["help"]) for v in res["violations"] if v["impact"] in ("serious", "critical")]
        print("axe-core violations:", [(v["impact"], v["id"]) for v in res["violations"]])
        assert not bad, bad
        page.screenshot(path=str(web_graph["shots"] / "1_idle.png"), full_page=True, timeout=60000)
    finally:
        ctx.close()


def wait_transfer(page, twists: TwistLog, timeout: float) -> bool:
    """True once the arm has moved 0.2 s into a transfer (the coordinator's execute stage), judged every 50 ms
    from this process's own /cmd_twist log and /feed feedback; False when the feed ends first (the page's state
    is read once a second for that: read through the browser's driver, its states came seconds apart on two
    loaded cores, and a predicate on them missed a whole transfer)."""
    end, look = time.monotonic() + timeout, 0.0
    while time.monotonic() < end:
        # (no upper bound: this process may have slept through the first seconds of the motion on two loaded
        # cores; a gap of 1 s: the admittance's stamps, those of its F/T samples, lagged the wall clock by more than
        # the 0.2 s default in a fresh clone's run, and the whole transfer was missed)
        # (and by arrival: in a fresh clone's run the close test saw a whole 4.5 s transfer as not moving, twice)
        moved = max(twists.moving_for(gap=1.0), twists.moving_for(gap=1.0, by_arrival=True))
        if twists.stage == "execute" and moved > 0.2:
            return True
        if time.monotonic() >= look:
            s = state(page)
            if s is not None and not s["feed"]["active"]:
                return False
            look = time.monotonic() + 1.0
        time.sleep(0.05)
    raise AssertionError(f"a transfer: not within {timeout:g} s; last state {json.dumps(state(page))[:1500]}")


def ended(s: dict, logs) -> str:
    """A feed's end for a failure's message: its status and message first, the page's last events, and what
    web_app.log says of stops and pages gone (a cancel that none of them explains came from the graph)."""
    said = []
    if logs is not None:
        with open(logs / "web_app.log", errors="replace") as f:
            said = [ln.strip()[:240] for ln in f if re.search(r"disconnect|socket ended|STOP|cancel", ln)]
    return (f"{s['feed']['status']}: {s['feed']['message']!r}; the page's events "
            f"{[e['text'][:120] for e in s.get('events', [])][-4:]}; web_app.log: {said[-4:]}; {s['feed']}")


def feed_until(page, twists: TwistLog, button: str, predicate, what: str, attempts: int = 3,
               on_start=None, logs=None) -> dict:
    """Click ``button`` (start / next bite) and wait until ``predicate(state)`` (None: until a transfer is under
    way, :func:`wait_transfer`); a feed that a stalled stream ended first (rosproc.host_stall: the host did not
    run the graph) is started again, counted and said; any other end fails."""
    for attempt in range(attempts):
        # (the buttons never navigate: no wait for one, which timed out at 30 s once on a starved renderer)
        page.click(button, no_wait_after=True, timeout=90000)
        wait_state(page, lambda s: s["feed"]["active"], 15.0, "the feed started")
        if on_start is not None:
            on_start()
        if predicate is None:
            if wait_transfer(page, twists, BITE_TIMEOUT):
                return {}
            s = state(page)
        else:
            hit: list = []  # (the predicate may read the time, e.g. TwistLog.moving: judged once per state)

            def done(s, hit=hit) -> bool:
                if predicate(s):
                    hit.append(s)
                    return True
                return not s["feed"]["active"]
            s = wait_state(page, done, BITE_TIMEOUT, what)
            if hit:
                return hit[0]
        if not host_stall(s["feed"]["message"]) or attempt == attempts - 1:
            raise AssertionError(f"{what}: the feed ended first: {ended(s, logs)}")
        print(f"{what}: the host stalled the graph ({s['feed']['message']}); again ({attempt + 2} of {attempts})")
        twists.sim_reset()
    raise AssertionError(what)


@web_app
@long_timeout
def test_a_bite_from_the_page_then_stop_stops_the_arm_within_200_ms(web_graph):
    twists, shots = web_graph["twists"], web_graph["shots"]
    reset_watchdog(web_graph)  # (a try before this one may have left its STOP latched)
    ctx, page = open_page(web_graph)
    try:
        page.fill("#max-bites", "2")
        wait_state(page, lambda s: s["food_choice"], 10.0, "the food to choose (fake_hardware's /sim/set_food)")
        page.select_option("#food", "carrot")  # a whole carrot put on the fork at the start
        transfer_seen = []

        def first_bite(s) -> bool:
            if s["feed"]["stage"] == "execute" and not transfer_seen:
                transfer_seen.append(True)
                shot(page, shots / "2_transfer.png")
            return s["feed"]["bites"] >= 1
        s = feed_until(page, twists, "#start", first_bite, "the first bite", logs=web_graph["logs"])
        assert any("a carrot of" in e["text"] for e in s["events"]), s["events"]
        assert page.inner_text("#bites") != "0"
        # (the planner, at nice 10 behind the loops, the camera and the browser, publishes /bite_plan after its
        # answer: on two saturated cores that came after the bite; its costs on the page are what is tested)
        s = wait_state(page, lambda s: s["plan"] is not None, 120.0, "the plan's costs (/bite_plan)")
        assert page.inner_text("#comfort") != "–"
        plot = canvas_pixels(page, "force")[:, :, :3].astype(int)
        line = (abs(plot[:, :, 0] - 11) < 40) & (abs(plot[:, :, 1] - 79) < 40) & (plot[:, :, 2] > 130)
        assert line.sum() > 50, "the force curve is not drawn"
        shot(page, shots / "3_bitten.png")
        # the second transfer: STOP while the arm moves, in the first seconds of its motion, by the coordinator's
        # own feedback (a press judged by the page's stage came with the fork at the goal or backing out: the
        # page's stage lagged the motion by seconds on two loaded cores)
        under_way = False  # (a transfer just started from the page)
        for attempt in range(3):
            # (the feed ended first: a stall, or the food gone) one more bite
            if not under_way and not wait_transfer(page, twists, BITE_TIMEOUT):
                s = state(page)
                print(f"the transfer did not come ({s['feed']['message']}): one more bite")
                twists.sim_reset()
                feed_until(page, twists, "#next", None, "a transfer under way", logs=web_graph["logs"])
            page.click("#stop", no_wait_after=True)
            t_press = page.evaluate("window.bite.stopAt") / 1000.0
            time.sleep(1.5)
            after = sorted(twists.since(t_press))
            before = [v for t, v in twists.since(t_press - 0.15) if t < t_press]
            if any(v >= 0.003 for v in before) or attempt == 2:
                break
            # (the fork came to rest between the check and the click: the stop is not timed by this press)
            print(f"STOP: the arm was not moving in the 150 ms before the press: not timed; again ({attempt + 2} of 3)")
            wait_state(page, lambda s: not s["feed"]["active"], 60.0, "the feed ended")
            page.click("#reset", no_wait_after=True, timeout=90000)
            wait_state(page, lambda s: s["watchdog"]["level"] in ("OK", "WARN"), 10.0, "the watchdog reset")
            twists.sim_reset()
            feed_until(page, twists, "#next", None, "a transfer under way", logs=web_graph["logs"])
            under_way = True
        assert any(v >= 0.003 for v in before), "the arm was not moving at the press in 3 tries: the stop is not timed"
        assert after, "no /cmd_twist stamped after the press reached this test (the stop cannot be timed)"
        assert after[-1][1] < 1e-9, "the arm still moves 1.5 s after STOP"
        # the stop: the first stamp from which every /cmd_twist is zero (a zero of the motion itself before it,
        # where the nominal passes through zero, is not the stop)
        moving_twists = [t for t, v in after if v >= 1e-9]
        zero = next(t for t, v in after if v < 1e-9 and (not moving_twists or t > moving_twists[-1]))
        first = next(t for t, v in after if v < 1e-9)
        latency = zero - t_press
        for name in sorted(os.listdir(web_graph["logs"])):  # where the stop went: page, watchdog, admittance
            with open(web_graph["logs"] / name, errors="replace") as f:
                for line in f:
                    if "STOP from the page" in line or "ESTOP" in line or "zero twists" in line:
                        print(f"{name}: {line.rstrip()[:300]}")
        with open(web_graph["logs"] / "web_app.log", errors="replace") as f:  # the press to the web app's e-stop
            sent = [float(m) for m in re.findall(r"STOP from the page.*?sent at (\d+\.\d+)", f.read())]
        sent = [t - t_press for t in sent if t > t_press - 0.5]
        print("STOP: the web app sent the e-stop " + (", ".join(f"{dt * 1e3:.0f}" for dt in sent) or "(not logged)")
              + " ms after the press (the socket and the POST)")
        print(f"STOP: /cmd_twist zero from {latency * 1e3:.0f} ms after the press on (by its stamps; the first "
              f"zero at {(first - t_press) * 1e3:.0f} ms, {len(moving_twists)} moving twists after the press; the "
              f"press at {t_press:.3f} on the page's clock)")
        assert latency <= 0.2
        s = wait_state(page, lambda s: s["watchdog"]["level"] == "FAULT" and "ESTOP" in s["watchdog"]["message"],
                       5.0, "the e-stop on the page")
        wait_state(page, lambda s: not s["feed"]["active"], 60.0, "the feed ended")
        shot(page, shots / "4_stopped.png")
        page.click("#reset", no_wait_after=True, timeout=90000)
        wait_state(page, lambda s: s["watchdog"]["level"] in ("OK", "WARN"), 10.0, "the watchdog reset")
    finally:
        ctx.close()


@web_app
@long_timeout
def test_a_page_that_closes_mid_transfer_stops_the_arm(web_graph):
    """The page's context closed mid-transfer (its socket closes): the server notices (Chromium took 0.4-2.4 s
    to close a context on two loaded cores, and once noticed its socket 1.7 s after the close returned: within
    disconnect_timeout as a silence, if not sooner), and the arm stops within 0.5 s of that."""
    page_gone_stops_the_arm(web_graph, "close", lambda ctx, page: ctx.close())


@web_app
@long_timeout
def test_a_browser_that_stops_answering_mid_transfer_stops_the_arm(web_graph):
    """Chromium's network service stopped mid-transfer (SIGSTOP: a phone off the network, a device that died; the
    socket is not closed and the server's pings go unanswered): the web_app counts the page gone after
    disconnect_timeout (2 s) and the arm stops; let go on, the page reconnects by itself."""
    stopped = []

    def go(ctx, page) -> None:
        stopped.extend(network_services())
        assert stopped, "no network service process of Chromium's to stop"
        for p in stopped:
            p.send_signal(signal.SIGSTOP)

    def come_back(page) -> None:
        for p in stopped:
            p.send_signal(signal.SIGCONT)
        stopped.clear()
        end = time.monotonic() + 30.0
        while page.inner_text("#connection") != "connected":
            assert time.monotonic() < end, f"the page did not reconnect: {page.inner_text('#connection')!r}"
            time.sleep(0.2)
    try:
        page_gone_stops_the_arm(web_graph, "network stop", go, come_back)
    finally:
        for p in stopped:
            p.send_signal(signal.SIGCONT)


# [s] web_app's disconnect_timeout default and the server's ping interval: a page gone is found within their sum
DISCONNECT_TIMEOUT = defaults(web_app_params.SCHEMA)["disconnect_timeout"] + PING_INTERVAL
DISCONNECTED = "the page that started the feed disconnected"


def log_stamp(path, text: str, after: float) -> float | None:
    """The stamp [s, wall clock] of the first line of a node's log that holds ``text``, stamped after ``after``."""
    for line in open(path, errors="replace"):
        m = re.match(r"\[\w+\] \[(\d+\.\d+)\]", line)
        if m and text in line and float(m.group(1)) > after:
            return float(m.group(1))
    return None


def page_gone_stops_the_arm(web_graph, how: str, go, come_back=None) -> None:
    """A transfer from a page, then ``go(ctx, page)``: the web_app says the page disconnected within
    disconnect_timeout + the ping interval + 1 s of it, and the arm is still from 0.5 s after that on."""
    twists, log = web_graph["twists"], web_graph["logs"] / "web_app.log"
    reset_watchdog(web_graph)
    twists.sim_reset()  # (the arm home and a whole carrot: the tests before may have eaten it)
    ctx, page = open_page(web_graph)
    closed = False
    try:
        feed_until(page, twists, "#next", None, "a transfer under way", logs=web_graph["logs"])
        t_go = time.time()
        go(ctx, page)
        t_gone = time.time()
        closed = how == "close"
        end = time.monotonic() + DISCONNECT_TIMEOUT + 5.0
        while (noticed := log_stamp(log, DISCONNECTED, t_go)) is None and time.monotonic() < end:
            time.sleep(0.1)
        assert noticed is not None, f"{how}: the web_app did not say the page went away ({DISCONNECT_TIMEOUT + 5:g} s)"
        time.sleep(max(0.0, noticed + 1.5 - time.time()))
        after = sorted(twists.since(t_go))
        moving = [(t, v) for t, v in after if v >= 1e-9]
        assert after and after[-1][1] < 1e-9, (f"{how}: the arm still moves 1.5 s after the web_app noticed; moving "
                                               f"twists [s after it, m/s]: "
                                               f"{[(round(t - noticed, 3), round(v, 4)) for t, v in moving[-5:]]}")
        # the stop: the first stamp from which every /cmd_twist is zero (a zero of the motion itself before it,
        # e.g. the admittance's zero twist when the F/T stream lapses for 20 ms, is not the stop)
        zero = next(t for t, v in after if v < 1e-9 and (not moving or t > moving[-1][0]))
        print(f"{how}: the web_app noticed {(noticed - t_gone) * 1e3:.0f} ms after the page was gone ({how} took "
              f"{(t_gone - t_go) * 1e3:.0f} ms); /cmd_twist zero from {(zero - noticed) * 1e3:.0f} ms after that")
        # (a close that left the socket open is found by the keepalive: up to a ping interval + the timeout after the
        # last pong, 3.0 s once on two loaded cores)
        assert noticed - t_gone < DISCONNECT_TIMEOUT + 1.0, f"{how}: noticed {noticed - t_gone:.2f} s after"
        assert zero - noticed < 0.5, f"{how}: the arm stopped {zero - noticed:.2f} s after the web_app noticed"
        if come_back is not None:
            come_back(page)
    finally:
        if not closed:
            ctx.close()
        reset_watchdog(web_graph)


def reset_watchdog(web_graph) -> None:
    """Clear the watchdog's latched faults through the web_app (an e-stop of this or an earlier try: a rerun starts
    clean); the feed may still be backing out of a cancel, so again once a second until the cause is gone (20 s)."""
    req = urllib.request.Request(web_graph["url"] + "api/command", data=b'{"type": "reset"}', method="POST")
    for _ in range(20):
        try:
            if json.load(urllib.request.urlopen(req, timeout=5))["ok"]:
                return
        except urllib.error.HTTPError:
            pass
        time.sleep(1.0)


def test_the_token_the_commands_and_the_origin_are_checked(tmp_path):
    import websockets.sync.client as wsc
    from websockets.exceptions import ConnectionClosed, InvalidStatus

    port = free_port()
    env = {**os.environ, "ROS_DOMAIN_ID": str(1 + (DOMAIN + 1) % 101), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    argv = [os.path.join(ROOT, ".venv", "bin", "bite-transfer"), "run", "bite_transfer_bringup", "web_app",
            "--ros-args", "-p", f"port:={port}", "-p", "token:=s3cret"]
    base = f"http://127.0.0.1:{port}"
    with process(argv, env=env):
        # (alone it serves in a few seconds; under `make test-web` the module's graph still runs beside it, and a
        # start there once took over 30 s)
        end = time.monotonic() + 120.0
        while True:
            try:
                urllib.request.urlopen(base + "/?token=s3cret", timeout=2)
                break
            except (urllib.error.URLError, ConnectionError):
                assert time.monotonic() < end, "web_app did not serve"
                time.sleep(0.3)

        def status(path: str, body: bytes | None = None) -> tuple[int, dict | str]:
            req = urllib.request.Request(base + path, data=body, method="POST" if body is not None else "GET")
            try:
                r = urllib.request.urlopen(req, timeout=5)
                code, text = r.status, r.read().decode()
            except urllib.error.HTTPError as exc:
                code, text = exc.code, exc.read().decode()
            try:
                return code, json.loads(text)
            except ValueError:
                return code, text
        assert status("/")[0] == 403 and status("/api/state")[0] == 403
        assert status("/api/command", b'{"type": "stop"}')[0] == 403
        assert status("/?token=wrong")[0] == 403
        assert status("/api/state?token=s3cret")[0] == 200
        code, reply = status("/api/command?token=s3cret", b'{"type": "start", "max_bites": 500}')
        assert code == 400 and "max_bites" in reply["message"]
        code, reply = status("/api/command?token=s3cret", b'{"type": "start", "food": "pizza"}')
        assert code == 400 and "food" in reply["message"]
        # (no fake_hardware on this domain: no food to choose, and the page is told so)
        code, reply = status("/api/command?token=s3cret", b'{"type": "start", "food": "carrot"}')
        assert code == 400 and "no food service" in reply["message"], reply
        assert status("/api/state?token=s3cret")[1]["food_choice"] is False
        code, reply = status("/api/command?token=s3cret", b'{"type": "publish", "topic": "/cmd_twist"}')
        assert code == 400 and "type" in reply["message"]
        code, reply = status("/api/command?token=s3cret", b"x" * 5000)
        assert code == 413
        code, reply = status("/api/command?token=s3cret", b'{"type": "stop"}')  # no watchdog on this domain
        assert code == 400 and "not available" in reply["message"]
        refused = (InvalidStatus, ConnectionClosed)  # (a 403 to the handshake, or a close)
        with pytest.raises(refused):
            with wsc.connect(f"ws://127.0.0.1:{port}/ws?token=s3cret", origin="http://evil.example",
                             open_timeout=5) as ws:
                ws.recv(timeout=5)
        with pytest.raises(refused):
            with wsc.connect(f"ws://127.0.0.1:{port}/ws", open_timeout=5) as ws:
                ws.recv(timeout=5)
        with wsc.connect(f"ws://127.0.0.1:{port}/ws?token=s3cret", origin=base, open_timeout=5) as ws:
            msg = json.loads(next(m for m in iter(lambda: ws.recv(timeout=5), None) if isinstance(m, str)))
            assert msg["type"] == "state" and msg["watchdog"]["level"] == "UNKNOWN"
            ws.send(json.dumps({"type": "reset", "extra": 1}))
            reply = next(json.loads(m) for m in iter(lambda: ws.recv(timeout=5), None)
                         if isinstance(m, str) and json.loads(m)["type"] == "reply")
            assert not reply["ok"] and "extra" in reply["message"]
        assert status("/api/state?token=s3cret")[0] == 200  # still serving
