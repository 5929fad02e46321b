"""The LCM <-> WebSocket bridge and the HTTP server of hhr-viewer (aiohttp).

One asyncio loop does everything: LCM's socket is a reader on the loop, each
message is decoded once and kept as an ``Outgoing`` whose frame is encoded
lazily (a 1 kHz state stream rate-limited to 100 Hz per client is encoded
100 times a second, not 1000), and each browser has a ``Client`` whose queue
holds at most one message per key (``encode.latest_key``): when a client is
slow, newer messages replace the unsent ones, so it never lags behind the bus,
it only skips. Trial events are never replaced.
"""
from __future__ import annotations

import asyncio
import hmac
import json
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from aiohttp import WSMsgType, web

from hhr import msgs
from hhr.bus import Bus, StatusReporter
from hhr.viewer import encode, questionnaire

CONTROL_EVENTS = {"start": 1, "stop": 2, "abort": 3}   # trial_event2_t.EVENT_*


class Outgoing:
    """One bus message on its way to the browsers; its frame is encoded at most once."""
    __slots__ = ("channel", "kind", "msg", "id", "_frame")

    def __init__(self, channel: str, kind: str, msg, mid: int):
        self.channel, self.kind, self.msg, self.id = channel, kind, msg, mid
        self._frame: str | bytes | None = None

    @property
    def frame(self) -> str | bytes:
        if self._frame is None:
            self._frame = encode.KINDS[self.kind][1](self.channel, self.id, self.msg)
        return self._frame


@dataclass(eq=False)   # identity: clients live in a set
class Client:
    ws: web.WebSocketResponse
    control: bool
    period_s: float                     # minimum interval between two frames of one pose key
    pending: dict = field(default_factory=dict)
    last_pose: dict = field(default_factory=dict)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sent: int = 0
    replaced: int = 0
    acked: int = -1            # frames the page says it has applied; -1: the page does not ack
    window: int = 8            # frames in flight before the sender waits for an ack (about one per channel)

    def ack(self, n: int):
        if n > self.acked:
            self.acked = n
            self.wake.set()

    def _can_send(self) -> bool:
        # The browser's network thread drains the socket whatever its main thread
        # is doing, so TCP back-pressure never reaches us when the page is slow
        # to apply: frames would queue inside the browser and it would lag. The
        # page acknowledges what it has applied each frame; with at most
        # `window` frames unacknowledged, the backlog stays here, in `pending`,
        # where newer messages replace older ones.
        return self.acked < 0 or self.sent - self.acked < self.window

    def offer(self, key: tuple, out: Outgoing, pose: bool):
        if key in self.pending:
            self.replaced += 1
            del self.pending[key]       # re-insert: keeps the queue in arrival order
        self.pending[key] = (out, pose)
        self.wake.set()

    async def run(self):
        """Send what is pending, oldest first; a pose key waits until ``period_s`` after its last frame."""
        loop = asyncio.get_running_loop()
        timer = None

        def _fire():
            nonlocal timer
            timer = None
            self.wake.set()

        while not self.ws.closed:
            await self.wake.wait()
            self.wake.clear()
            next_due = None
            for key in list(self.pending):
                if not self._can_send():
                    break                        # the ack wakes us
                item = self.pending.get(key)
                if item is None:
                    continue
                out, pose = item
                now = loop.time()
                if pose:
                    due = self.last_pose.get(key, -1e9) + self.period_s
                    if now < due:
                        next_due = due if next_due is None else min(next_due, due)
                        continue
                    self.last_pose[key] = now
                del self.pending[key]
                try:
                    frame = out.frame
                except Exception:   # a message the encoder rejects is counted by the bridge, never sent
                    continue
                try:
                    if isinstance(frame, bytes):
                        await self.ws.send_bytes(frame)
                    else:
                        await self.ws.send_str(frame)
                except (ConnectionResetError, RuntimeError):
                    return
                self.sent += 1
            if next_due is not None and timer is None:
                timer = loop.call_at(next_due, _fire)


class Bridge:
    """Subscribes the viewer's channels, fans messages out to clients, publishes control."""

    HEAT_PERIOD_S = 0.05   # the heatmap is recomputed at most 20 times a second (a burst of progress: once)

    def __init__(self, bus: Bus, channels: dict[str, str], pose_hz: float, status: StatusReporter,
                 heatmap=None):
        self.bus, self.channels, self.status = bus, channels, status
        self.heatmap = heatmap                    # hhr.viewer.heatmap.LiveHeatmap of the scene, or None
        self._heat_due = False
        self._heat_last = -1e9
        self._heat_u = 0
        self.forms = questionnaire.Forms()
        self.form_events: dict[int, asyncio.Event] = {}
        self.period_s = 1.0 / pose_hz
        self.clients: set[Client] = set()
        self.latest: dict[tuple, Outgoing] = {}   # the newest message per key, sent to a client on connect
        self.counts: Counter = Counter()          # channel -> messages received
        self.bad_frames = 0
        self.paint_mirrors: dict = {}            # paint channel -> hhr.paint_wire.PaintMirror
        self.bus_now_us: int | None = None        # newest utime seen on a data channel
        self._seq = 0
        self.rates: dict[str, float] = {}
        self._rate_prev: tuple[float, Counter] | None = None
        for ch, kind in channels.items():
            if kind not in encode.KINDS:
                raise ValueError(f"channel {ch}: unknown kind {kind!r} (known: {', '.join(encode.KINDS)})")
            cls = getattr(msgs, encode.KINDS[kind][0])
            bus.subscribe(ch, cls, self._handler(ch, kind))

    def _handler(self, ch: str, kind: str):
        pose = encode.KINDS[kind][2]

        def on_msg(m):
            self._seq += 1
            self.counts[ch] += 1
            if kind != "status":   # RIG_STATUS from the runner is stamped with wall time
                self.bus_now_us = m.utime if self.bus_now_us is None else max(self.bus_now_us, m.utime)
            if kind == "paint":
                m = self._paint_view(ch, m)
                if m is None:
                    return
            out = Outgoing(ch, kind, m, self._seq)
            if kind == "paint":
                try:
                    out.frame   # encode now: a malformed state is counted here, once
                except ValueError as e:
                    self.bad_frames += 1
                    self.status.message = str(e)
                    return
            key = encode.latest_key(kind, ch, m)
            self.latest[key] = out
            if kind == "trial":
                key = (ch, self._seq)
            for c in self.clients:
                c.offer(key, out, pose)
            if kind == "line" and self.heatmap is not None:
                if self.heatmap.update(m.line_id, m.start_completion, m.end_completion, m.completed):
                    self._heat_u = max(self._heat_u, m.utime)
                    self._schedule_heat()
        return on_msg

    def _paint_view(self, ch: str, m):
        """Apply a paint update to this channel's mirror; the whole state to send, or None."""
        from hhr.paint_wire import PaintMirror
        mirror = self.paint_mirrors.get(ch)
        if mirror is None:
            mirror = self.paint_mirrors[ch] = PaintMirror()
        if not mirror.apply(m):
            self.bad_frames += 1
            self.status.message = mirror.last_error
            return None
        return mirror.view()

    def paint_counters(self) -> dict:
        """Per paint channel: updates missed, recovered, ... (for RIG_STATUS)."""
        out = {}
        for ch, mirror in self.paint_mirrors.items():
            out.update(mirror.counters(f"paint:{ch}"))
        return out

    def _schedule_heat(self):
        if self._heat_due:
            return
        self._heat_due = True
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:          # no loop (unit tests drive the bridge by hand): now
            self.send_heat()
            return
        wait = self._heat_last + self.HEAT_PERIOD_S - loop.time()
        loop.call_later(max(0.0, wait), self.send_heat)

    def send_heat(self):
        """Recompute the heatmap (octree radius queries) and offer it to every client."""
        self._heat_due = False
        try:
            self._heat_last = asyncio.get_running_loop().time()
        except RuntimeError:
            pass
        self.heatmap.compute()
        self._seq += 1
        self.broadcast(("HEATMAP",), self.heatmap.frame(self._seq + 1, self._heat_u))
        self.status.count("heatmaps_sent")

    def broadcast(self, key: tuple, frame: str, keep: bool = True):
        """A frame made here (not from the bus) to every client; ``keep``: also to those connecting later."""
        self._seq += 1
        out = Outgoing(key[0], "made", None, self._seq)
        out._frame = frame
        if keep:
            self.latest[key] = out
        else:
            self.latest.pop(key, None)
        for c in self.clients:
            c.offer(key, out, False)

    def open_form(self, request) -> dict:
        """A questionnaire form from the study runner, shown in every page with the token."""
        form = self.forms.open(questionnaire.check_request(request))
        self.form_events[form["fid"]] = asyncio.Event()
        self.broadcast(("FORM", form["fid"]), questionnaire.frame(form))
        self.status.count("forms_opened")
        return form

    def answer_form(self, fid, answer) -> dict:
        stored = self.forms.answer(fid, answer)
        self.form_events[fid].set()
        self.broadcast(("FORM", fid), json.dumps({"t": "form", "fid": fid, "done": True}), keep=False)
        self.status.count("forms_answered")
        return stored

    def attach(self, client: Client):
        self.clients.add(client)
        for key, out in list(self.latest.items()):
            client.offer(key, out, False)

    def detach(self, client: Client):
        self.clients.discard(client)

    def now_us(self) -> int:
        """Bus time for messages the viewer publishes: the newest utime seen, else the wall clock."""
        return self.bus_now_us if self.bus_now_us is not None else int(time.time() * 1e6)

    def publish_trial(self, req: dict) -> msgs.trial_event2_t:
        """Publish a TRIAL event from a control request (raises ValueError naming the bad field)."""
        ev = req.get("event")
        if ev not in CONTROL_EVENTS:
            raise ValueError(f"event: expected one of {', '.join(CONTROL_EVENTS)}, got {ev!r}")
        m = msgs.trial_event2_t()
        m.utime = self.now_us()
        m.event = CONTROL_EVENTS[ev]
        for k, tp in (("study", str), ("condition", str), ("task", str), ("detail", str),
                      ("participant", int), ("trial", int)):
            v = req.get(k, tp())
            if not isinstance(v, tp) or isinstance(v, bool):
                raise ValueError(f"{k}: expected {'a string' if tp is str else 'an integer'}, got {v!r}")
            setattr(m, k, v)
        self.bus.publish("TRIAL", m)
        self.status.count("trial_events_published")
        return m

    def rates_frame(self) -> str:
        """Messages per second of wall time on each channel since the previous call."""
        now = time.monotonic()
        if self._rate_prev is not None:
            dt = now - self._rate_prev[0]
            if dt > 0:
                self.rates = {ch: (self.counts[ch] - self._rate_prev[1][ch]) / dt for ch in self.channels}
        self._rate_prev = (now, Counter(self.counts))
        return json.dumps({"t": "rates", "hz": {k: round(v, 1) for k, v in self.rates.items()},
                           "clients": len(self.clients), "bus_now": self.bus_now_us})


def make_app(bridge: Bridge, token: str, web_dir: Path, scene: dict | None) -> web.Application:
    """The HTTP side: the page, /api/scene, /api/status, /api/trial and /api/questionnaire (token)
    and /ws (see ``Routes``)."""
    r = Routes(bridge, token, web_dir, scene)
    app = web.Application()
    app.router.add_get("/", r.index)
    app.router.add_get("/ws", r.ws_handler)
    app.router.add_get("/api/scene", r.api_scene)
    app.router.add_get("/api/status", r.api_status)
    app.router.add_post("/api/trial", r.api_trial)
    app.router.add_post("/api/questionnaire", r.api_form)
    app.router.add_get("/api/questionnaire/{fid}", r.api_form_answer)
    app.router.add_static("/static/", web_dir, show_index=False)
    return app


class Routes:
    """The request handlers of ``make_app``: the token check, the WebSocket (one reader per page:
    acks, trial events, questionnaire answers) and the HTTP API."""

    def __init__(self, bridge: Bridge, token: str, web_dir: Path, scene: dict | None):
        self.bridge, self.token, self.web_dir, self.scene = bridge, token, web_dir, scene
        self.scene_bytes = json.dumps(scene, separators=(",", ":")).encode() if scene is not None else b""

    # --- the token
    def has_token(self, req: web.Request) -> bool | None:
        """True: right token; False: a wrong one (refused); None: none given (read-only)."""
        given = req.query.get("token")
        auth = req.headers.get("Authorization", "")
        if auth.startswith("Bearer "):
            given = auth[7:]
        if given is None or given == "":
            return None
        return hmac.compare_digest(given.encode(), self.token.encode())

    def require_token(self, req: web.Request, what: str) -> None:
        """HTTP 403 ("<what> needs the token"), counted, unless the request carries the token."""
        if not self.has_token(req):
            self.bridge.status.count("control_refused")
            raise web.HTTPForbidden(text=f"{what} the token\n")

    # --- the WebSocket
    async def ws_handler(self, req: web.Request):
        bridge = self.bridge
        ok = self.has_token(req)
        if ok is False:
            bridge.status.count("ws_refused")
            raise web.HTTPForbidden(text="wrong token\n")
        ws = web.WebSocketResponse(heartbeat=20, max_msg_size=1 << 16)
        await ws.prepare(req)
        client = Client(ws, control=bool(ok), period_s=bridge.period_s)
        await ws.send_str(json.dumps({"t": "hello", "version": encode.PROTOCOL_VERSION,
                                      "control": client.control, "scene": self.scene is not None,
                                      "pose_hz": round(1 / bridge.period_s, 3),
                                      "channels": bridge.channels}))
        bridge.attach(client)
        bridge.status.count("ws_clients")
        sender = asyncio.create_task(client.run())
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    await self.ws_request(client, ws, msg.data)
        finally:
            bridge.detach(client)
            client.wake.set()
            sender.cancel()
        return ws

    async def ws_request(self, client: Client, ws, text: str) -> None:
        """One request from a page: ``ack``, ``trial`` or ``answer`` (the last two need the token);
        a malformed one is answered with an error naming what is wrong, and counted."""
        req_msg = None
        try:
            req_msg = json.loads(text)
            if not isinstance(req_msg, dict):
                raise ValueError("expected a JSON object")
            kind = req_msg.get("t")
            if kind == "ack":
                n = req_msg.get("n")
                if not isinstance(n, int) or isinstance(n, bool):
                    raise ValueError("ack: n must be an integer")
                client.ack(n)
            elif kind == "trial":
                await self._ws_trial(client, ws, req_msg)
            elif kind == "answer":
                await self._ws_answer(client, ws, req_msg)
            else:
                raise ValueError(f"t: unknown request {kind!r}")
        except (ValueError, TypeError) as e:   # (AnswerError is a ValueError)
            self.bridge.status.count("bad_requests")
            err: dict[str, object] = {"t": "error", "error": str(e)}
            if isinstance(req_msg, dict) and req_msg.get("t") == "answer":
                err["fid"] = req_msg.get("fid")
            await ws.send_str(json.dumps(err))

    async def _refused(self, client: Client, ws, error: str, **ref) -> bool:
        """True, after answering ``error`` (counted), when the page holds no control token."""
        if client.control:
            return False
        self.bridge.status.count("control_refused")
        await ws.send_str(json.dumps({"t": "error", "error": error, **ref}))
        return True

    async def _ws_trial(self, client: Client, ws, req_msg: dict) -> None:
        if await self._refused(client, ws, "control needs the token", ref=req_msg.get("ref")):
            return
        m = self.bridge.publish_trial(req_msg)
        await ws.send_str(json.dumps({"t": "ok", "ref": req_msg.get("ref"), "utime": m.utime}))

    async def _ws_answer(self, client: Client, ws, req_msg: dict) -> None:
        if await self._refused(client, ws, "answers need the token", fid=req_msg.get("fid")):
            return
        try:
            self.bridge.answer_form(req_msg.get("fid"), req_msg.get("answer"))
        except KeyError as e:
            raise ValueError(e.args[0]) from None
        await ws.send_str(json.dumps({"t": "ok", "ref": f"form {req_msg.get('fid')}", "fid": req_msg.get("fid")}))

    # --- the HTTP API
    async def api_trial(self, req: web.Request):
        self.require_token(req, "control needs")
        try:
            body = await req.json()
            if not isinstance(body, dict):
                raise ValueError("expected a JSON object")
            m = self.bridge.publish_trial(body)
        except (ValueError, TypeError) as e:
            raise web.HTTPBadRequest(text=f"{e}\n")
        return web.json_response({"ok": True, "utime": m.utime})

    async def api_form(self, req: web.Request):
        self.require_token(req, "questionnaires need")
        try:
            form = self.bridge.open_form(await req.json())
        except (ValueError, TypeError) as e:
            raise web.HTTPBadRequest(text=f"{e}\n")
        return web.json_response({"fid": form["fid"]})

    async def api_form_answer(self, req: web.Request):
        """The answer to form ID once given: {"answered": true, "answer"}; after ?wait=S s without, false."""
        self.require_token(req, "questionnaires need")
        bridge = self.bridge
        try:
            fid = int(req.match_info["fid"])
            wait = min(60.0, max(0.0, float(req.query.get("wait", "0"))))
        except ValueError:
            raise web.HTTPBadRequest(text="form id and ?wait= must be numbers\n") from None
        if fid not in bridge.forms.forms:
            raise web.HTTPNotFound(text=f"no form {fid}\n")
        if fid not in bridge.forms.answers and wait > 0:
            try:
                await asyncio.wait_for(bridge.form_events[fid].wait(), wait)
            except asyncio.TimeoutError:
                pass
        if fid in bridge.forms.answers:
            return web.json_response({"answered": True, "answer": bridge.forms.answers[fid]})
        return web.json_response({"answered": False})

    async def api_scene(self, _req):
        if self.scene is None:
            raise web.HTTPNotFound(text="no scene (start hhr-viewer with --scene FILE)\n")
        return web.Response(body=self.scene_bytes, content_type="application/json")

    async def api_status(self, _req):
        b = self.bridge
        return web.json_response({"clients": len(b.clients), "counts": dict(b.counts),
                                  "rates": b.rates, "bad_frames": b.bad_frames,
                                  "bus_now": b.bus_now_us,
                                  "sent": sum(c.sent for c in b.clients),
                                  "replaced": sum(c.replaced for c in b.clients)})

    async def index(self, _req):
        return web.FileResponse(self.web_dir / "index.html", headers={"Cache-Control": "no-cache"})
