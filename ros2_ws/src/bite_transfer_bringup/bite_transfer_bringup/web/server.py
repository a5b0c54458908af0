"""The web app's HTTP and WebSocket server (Starlette on uvicorn; no rclpy here).

    GET  /              the page (static/index.html; the CSS and JavaScript under /static/)
    GET  /api/state     the PageState snapshot as JSON
    POST /api/command   one command (commands.py) as JSON: {"ok": bool, "message": str}
    WS   /ws            the snapshot every 1 / update_rate s and each new camera frame (a binary
                        JPEG message, at most camera_rate a second), while fewer than MAX_IN_FLIGHT
                        of them wait for the page's {"type": "ack", "n": messages received}; commands
                        in, replies out

Every route needs ``?token=T`` (or the header ``X-Bite-Token: T``) when a token is set; a
WebSocket must come from the page's own origin.  ``actions.on_command(Command) -> (ok, message)``
is the node's; it runs in a worker thread, so a slow service never blocks the stream.  A stop is
sent at once from the event loop (``actions.send_stop()``: it never blocks), and only the wait
for its answer (``actions.finish_stop(sent) -> (ok, message)``) goes to a worker thread.  When the
socket that started a feed closes and ``stop_on_disconnect`` is on, the node gets a ``stop``.  A
socket whose browser does not answer the server's WebSocket ping (every PING_INTERVAL s) within
``disconnect_timeout`` s is closed as gone (uvicorn's keepalive), so a browser that goes away
without closing anything (a phone off the network, a device that died) stops the feed it started
too.  The browser's network stack answers the pings, not the page's JavaScript, but only as far
as the page has taken what came before them: the stream waits while MAX_IN_FLIGHT messages wait
for the page's acknowledgement, so a page whose script is busy or starved for a while (a renderer
on two loaded cores) gets no backlog and is not taken for gone.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import os
import threading
import time
from dataclasses import dataclass
from urllib.parse import urlparse

from bite_transfer_core.realtime import set_fifo

from bite_transfer_bringup.web.commands import MAX_COMMAND_BYTES, CommandError, parse_command
from bite_transfer_bringup.web.state import PageState

STATIC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "static")
HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer",
           "Content-Security-Policy": "default-src 'self'; img-src 'self' blob: data:; connect-src 'self'; "
                                      "style-src 'self'; script-src 'self'; frame-ancestors 'none'"}


@dataclass(frozen=True)
class ServerConfig:
    host: str = "127.0.0.1"
    port: int = 8080
    token: str = ""
    stop_on_disconnect: bool = True
    update_rate: float = 10.0  # [Hz] snapshots per socket
    camera_rate: float = 5.0  # [Hz] camera frames per socket at most
    priority: int = 0  # SCHED_FIFO priority of the server's thread (0: the process's own policy)
    disconnect_timeout: float = 2.0  # [s] a ping unanswered this long: the socket is closed as gone


PING_INTERVAL = 0.5  # [s] the server's WebSocket pings to each page (a pong ends the wait for it)
# Messages (states and camera frames) sent to a page and not yet acknowledged by its script ({"type": "ack",
# "n": messages received}): the stream waits beyond this.  Without it a page whose renderer was starved (two
# loaded cores) got a backlog, and its browser's network service, which hands a socket's frames to the page only
# as the page takes them, read no further: the server's ping behind them went unanswered for 2 s and the page
# was taken for gone mid-feed (an arm stopped by a page that was there).  Now a starved page gets the newest
# state when it catches up, and the pings get through.
MAX_IN_FLIGHT = 4


class FeedOwner:
    """Which client started the feed that runs, and so whose going stops it: that feed only.  A page closed
    just before another page (or its own reload) starts a feed may be seen gone seconds later (a close that
    Chromium finished late, or the keepalive); its going must not stop the new feed, which it did not start
    (seen: a feed cancelled in its first perception by the close of the page before)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._who: object = None
        self._serial = 0

    def started(self, who: object, serial: int) -> None:
        """``who`` started the feed of serial ``serial`` (PageState.start_feed)."""
        with self._lock:
            self._who, self._serial = who, int(serial)

    def gone(self, who: object, serial_now: int, active: bool) -> bool:
        """``who`` went away while the feed of ``serial_now`` is ``active`` or not: whether to stop it."""
        with self._lock:
            if self._who is not who:
                return False
            mine = self._serial == serial_now
            self._who = None
            return mine and active


def make_app(state: PageState, actions, config: ServerConfig, log=print):
    """The Starlette application."""
    from starlette.applications import Starlette
    from starlette.responses import FileResponse, JSONResponse, PlainTextResponse
    from starlette.routing import Mount, Route, WebSocketRoute
    from starlette.staticfiles import StaticFiles
    from starlette.websockets import WebSocketDisconnect

    owner = FeedOwner()  # the client that started the running feed

    def authorised(request) -> bool:
        if not config.token:
            return True
        given = request.query_params.get("token") or request.headers.get("x-bite-token") or ""
        return hmac.compare_digest(given.encode(), config.token.encode())

    async def run_command(obj, who) -> dict:
        try:
            cmd = parse_command(obj)
        except CommandError as exc:
            return {"ok": False, "message": str(exc)}
        if cmd.type == "stop":  # sent from this loop at once; only the wait for its answer goes to a thread
            ok, message = await asyncio.to_thread(actions.finish_stop, actions.send_stop())
        else:
            ok, message = await asyncio.to_thread(actions.on_command, cmd)
        if ok and cmd.type in ("start", "next_bite"):  # (a start is refused while a feed runs: this is its serial)
            owner.started(who, state.feed_now()[0])
        state.event(f"{cmd.type}: {'ok' if ok else 'refused'}: {message}")
        return {"ok": bool(ok), "message": message}

    async def page(request):
        if not authorised(request):
            return PlainTextResponse("403: a token is needed (?token=...)", status_code=403, headers=HEADERS)
        return FileResponse(os.path.join(STATIC, "index.html"), headers=HEADERS)

    async def api_state(request):
        if not authorised(request):
            return JSONResponse({"error": "token"}, status_code=403, headers=HEADERS)
        return JSONResponse(state.snapshot(), headers=HEADERS)

    async def api_command(request):
        if not authorised(request):
            return JSONResponse({"ok": False, "message": "token"}, status_code=403, headers=HEADERS)
        body = await request.body()
        if len(body) > MAX_COMMAND_BYTES:
            return JSONResponse({"ok": False, "message": "command: too long"}, status_code=413, headers=HEADERS)
        try:
            obj = json.loads(body or b"null")
        except ValueError:
            return JSONResponse({"ok": False, "message": "command: not JSON"}, status_code=400, headers=HEADERS)
        reply = await run_command(obj, "http")
        return JSONResponse(reply, status_code=200 if reply["ok"] else 400, headers=HEADERS)

    async def socket(ws):
        origin = ws.headers.get("origin")
        host = ws.headers.get("host", "")
        if not authorised(ws) or (origin and urlparse(origin).netloc != host):
            await ws.close(code=1008)
            return
        await ws.accept()
        who = object()
        stop = asyncio.Event()
        flow = {"sent": 0, "acked": 0}  # messages sent to this page, and those its script said it received

        async def sender():
            last_seq, period = 0, 1.0 / config.update_rate
            tick = time.monotonic()
            try:
                while not stop.is_set():
                    frame = state.latest_frame()
                    now = time.monotonic()
                    if (frame is not None and frame.seq != last_seq  # (the node makes them at camera_rate)
                            and flow["sent"] - flow["acked"] < MAX_IN_FLIGHT - 1):  # (room for the state)
                        flow["sent"] += 1  # (counted before it goes: a reply may be sent while it waits)
                        await ws.send_bytes(frame.jpeg)
                        last_seq = frame.seq
                    if flow["sent"] - flow["acked"] < MAX_IN_FLIGHT:
                        flow["sent"] += 1
                        await ws.send_text(json.dumps({"type": "state", **state.snapshot(now)}, allow_nan=False))
                    tick = max(tick + period, time.monotonic())  # (a fixed rate, no backlog after a stall)
                    await asyncio.sleep(tick - time.monotonic())
            except Exception as exc:  # a closed socket ends it; anything else is a bug to see in the log
                if not stop.is_set() and not isinstance(exc, (WebSocketDisconnect, RuntimeError)):
                    log(f"the page's stream ended: {exc!r}")

        state.viewer(+1)
        task = asyncio.create_task(sender())
        try:
            while True:
                text = await ws.receive_text()
                if len(text) > MAX_COMMAND_BYTES:
                    reply = {"ok": False, "message": "command: too long"}
                else:
                    try:
                        obj = json.loads(text)
                    except ValueError:
                        obj = None
                    if isinstance(obj, dict) and obj.get("type") == "ack" and set(obj) == {"type", "n"}:
                        n = obj["n"]  # (no reply: the stream's flow control, not a command)
                        if isinstance(n, int) and not isinstance(n, bool) and 0 <= n <= flow["sent"]:
                            flow["acked"] = max(flow["acked"], n)
                        continue
                    reply = await run_command(obj, who) if obj is not None else {"ok": False,
                                                                                  "message": "command: not JSON"}
                flow["sent"] += 1  # (the page counts every message it receives)
                await ws.send_text(json.dumps({"type": "reply", **reply}))
        except WebSocketDisconnect as exc:
            if exc.code not in (1000, 1001):  # (no close from the browser: uvicorn's keepalive ended it, or TCP did)
                log(f"a page's socket ended without a close from its browser (code {exc.code}: a ping unanswered "
                    f"for {config.disconnect_timeout:g} s, or the connection lost): it counts as gone")
        except RuntimeError:
            pass
        finally:
            stop.set()
            task.cancel()
            state.viewer(-1)
            if owner.gone(who, *state.feed_now()) and config.stop_on_disconnect:
                log("the page that started the feed disconnected: stop (stop_on_disconnect)")
                ok, message = await asyncio.to_thread(actions.finish_stop, actions.send_stop())
                state.event(f"browser disconnected: stop: {message}")

    routes = [Route("/", page), Route("/api/state", api_state), Route("/api/command", api_command, methods=["POST"]),
              WebSocketRoute("/ws", socket), Mount("/static", StaticFiles(directory=STATIC), name="static")]
    return Starlette(routes=routes)


class WebServer:
    """uvicorn serving :func:`make_app` in a thread of its own; ``port`` 0 picks a free one."""

    def __init__(self, state: PageState, actions, config: ServerConfig, log=print):
        import uvicorn

        self.config = config
        app = make_app(state, actions, config, log)
        self._server = uvicorn.Server(uvicorn.Config(app, host=config.host, port=config.port, log_level="warning",
                                                     ws="websockets-sansio", ws_per_message_deflate=False,
                                                     ws_ping_interval=PING_INTERVAL,
                                                     ws_ping_timeout=config.disconnect_timeout,
                                                     lifespan="off", access_log=False))
        # (no per-message deflate: the frames are JPEG already and a state is a few kB on loopback or a LAN;
        # compressing them was 4 % of the node's samples, on the thread that reads a STOP)
        self._server.install_signal_handlers = lambda: None  # (the node owns SIGINT)
        def run() -> None:
            if config.priority:  # this thread only (its event loop reads every command, STOP among them)
                log(f"the server's thread: {set_fifo(config.priority)}")
            self._server.run()
        self._thread = threading.Thread(target=run, name="web_app_server", daemon=True)

    def start(self, timeout: float = 10.0) -> int:
        """Serve; the bound port once listening (ValueError naming host and port if it could not bind)."""
        self._thread.start()
        end = time.monotonic() + timeout
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > end:
                raise ValueError(f"host/port: could not serve on {self.config.host}:{self.config.port} "
                                 "(taken, or not an address of this machine)")
            time.sleep(0.02)
        return self._server.servers[0].sockets[0].getsockname()[1]

    def stop(self) -> None:
        self._server.should_exit = True
        self._thread.join(timeout=5.0)
