"""hhr-foxglove: the live bus over the Foxglove WebSocket protocol, for the Foxglove app.

Every hhr message on the bus goes out on a topic named after its channel (JSON,
with the JSON Schema generated from lcmtypes/*.lcm), plus the same derived
topics as ``hhr log export`` (/tf, /scene/drawing, /scene/paint, /log,
/hhr/error): one converter serves both. A message's time is when this server
received it, as the logger's log time is in an export (bus time is in the
message itself: its utime); RIG_STATUS is stamped with bus time.

In Foxglove: Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8766
(the URL this prints), then import the layout config/foxglove/hhr.json.

Listens on 127.0.0.1 by default, as hhr-viewer does. Any other address needs
--token SECRET (or --token auto, printed): the server then speaks TLS (wss://,
--cert/--key or a generated self-signed certificate, as hhr-viewer) and a
connection must carry the token, as ``?token=SECRET`` in the URL or an
``Authorization: Bearer`` header; others are refused with 403. (Foxglove has no
read-only/control split to fall back on, as the viewer's pages have: everything
it gets is the whole bus, so the token gates the connection itself.)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from hhr.foxglove.convert import Converter, Topic

DEFAULT_PORT = 8766    # hhr-viewer has 8765 (and Foxglove's own default)


class LiveSink:
    """Converter output -> Foxglove SDK channels (created on first use, advertised to connected apps)."""

    def __init__(self, context):
        self.context = context
        self.channels: dict[tuple, Any] = {}     # Topic.key -> foxglove.Channel

    def channel(self, t: Topic) -> Any:
        ch = self.channels.get(t.key)
        if ch is None:
            from foxglove import Channel, Schema
            ch = Channel(t.topic, schema=Schema(name=t.schema_name, encoding=t.schema_encoding, data=t.schema_data),
                         message_encoding=t.message_encoding, context=self.context, metadata=dict(t.metadata))
            self.channels[t.key] = ch
        return ch

    def write(self, t: Topic, data: bytes, log_ns: int):
        self.channel(t).log(data, log_time=log_ns)


def build_parser():
    from hhr import process
    p = process.parser("hhr-foxglove", __doc__, config=False)
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; others need --token)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0 = any free one)")
    p.add_argument("--fixed-port", action="store_true",
                   help="fail if --port is taken (default: on localhost take the next free one of 20, printed)")
    p.add_argument("--token", default="", help="connection token beyond localhost; 'auto' generates one (printed)")
    p.add_argument("--cert", help="PEM certificate for wss:// (beyond localhost; default: self-signed)")
    p.add_argument("--key", help="PEM private key for --cert")
    p.add_argument("--cert-dir", help="where a generated self-signed certificate is kept (as hhr-viewer's)")
    p.add_argument("--scene", help="scene JSON (task lines, spray target mesh) for /scene/*, e.g. the run's scene.json")
    return p


def main(argv=None, bus=None) -> int:
    from hhr import process
    return process.main("hhr-foxglove", build_parser(), run, argv, bus)


def run(proc, args) -> int:
    from hhr.viewer.certs import is_loopback
    local = is_loopback(args.host)
    if not 0 <= args.port <= 65535:
        print(f"hhr-foxglove: --port {args.port} is not a TCP port", file=sys.stderr)
        return 2
    if not local and not args.token:
        print(f"hhr-foxglove: listening on {args.host} (beyond localhost) needs a token: "
              f"give --token SECRET or --token auto", file=sys.stderr)
        return 2
    if bool(args.cert) != bool(args.key):
        print("hhr-foxglove: --cert and --key: give both or neither", file=sys.stderr)
        return 2
    scene = None
    from hhr.viewer import scene as hscene
    if args.scene and Path(args.scene).exists():
        try:
            scene = hscene.load(args.scene)
        except (OSError, hscene.SceneError) as e:
            print(f"hhr-foxglove: {e}", file=sys.stderr)
            return 2
    import foxglove

    from hhr.bus import SUBSCRIPTION_QUEUE
    bus = proc.open_bus(args.lcm_url)
    status = proc.status(bus, "foxglove")
    conv = Converter(scene=scene)
    ctx = foxglove.Context()
    sink = LiveSink(ctx)

    def wanted(t: Topic) -> bool:
        """/tf is built once (so it is advertised), then only while someone subscribes to it."""
        ch = sink.channels.get(t.key)
        return ch is None or ch.has_sinks()
    conv.wanted = wanted
    # the SDK's server: on the asked address when local; behind the token gate (gate.py) otherwise
    server = None
    ports = [args.port] if not local or args.port == 0 or args.fixed_port else range(args.port, args.port + 20)
    for port in ports:
        try:
            server = foxglove.start_server(name="hhr", host="127.0.0.1" if not local else args.host,
                                           port=port if local else 0, context=ctx,
                                           capabilities=[foxglove.Capability.Time])
            break
        except RuntimeError as e:   # the SDK's error on a taken port
            err = e
    if server is None:
        print(f"hhr-foxglove: cannot listen on {args.host}:{args.port}"
              f"{'' if len(ports) == 1 else f'..{ports[-1]}'}: {err}", file=sys.stderr)
        return 2
    gate = None
    if local:
        url = f"ws://{args.host}:{server.port}"
        print(f"hhr-foxglove: serving {url} on {bus.url}", flush=True)
    else:
        import secrets

        from hhr.foxglove.gate import TokenGate
        token = secrets.token_urlsafe(16) if args.token == "auto" else args.token
        try:
            gate = TokenGate(args.host, args.port, upstream_port=server.port, token=token,
                             cert=args.cert, key=args.key, cert_dir=args.cert_dir, counters=status)
            gate.start()
        except (OSError, ValueError) as e:
            print(f"hhr-foxglove: cannot listen on {args.host}:{args.port}: {e}", file=sys.stderr)
            server.stop()
            return 2
        shown = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
        print(f"hhr-foxglove: serving wss://{shown}:{gate.port}/?token={token} on {bus.url}", flush=True)
        if gate.fingerprint:
            print(f"hhr-foxglove: self-signed certificate SHA-256 {gate.fingerprint}", flush=True)

    now_ns = [0]     # receive time of the latest message
    bus_us = [0]     # bus time (utime) of the latest message: RIG_STATUS is stamped with it
    convert, write = conv.convert, sink.write

    # A channel whose outputs nobody subscribes to is not converted (an IMU at 1 kHz costs as much as
    # STATE_ROBOT), except once a second: that keeps its topics advertised, lets a derived topic that
    # needs other messages first (/hhr/error) appear, and refreshes the converter's state.
    produced: dict[str, tuple] = {}     # channel -> (SDK channels of its last conversion, time of it)
    time_ns = time.time_ns
    counters = status.counters
    sink_channels = sink.channels

    def on_msg(channel: str, data: bytes):
        t_ns = time_ns()
        last = produced.get(channel)
        if last is not None and t_ns - last[1] < 1_000_000_000:
            for c in last[0]:
                if c.has_sinks():
                    break
            else:
                counters["not_subscribed"] += 1
                return
        outs = convert(channel, data, t_ns)
        if not outs:
            counters["undecoded"] += 1
            return
        chans: tuple[Any, ...]
        if len(outs) == 1:      # most messages: no derived topic, or it is not wanted
            t, d, pub = outs[0]
            ch = sink_channels.get(t.key) or sink.channel(t)
            ch.log(d, log_time=t_ns)
            chans = (ch,)
        else:
            logged = []
            for t, d, pub in outs:
                ch = sink_channels.get(t.key) or sink.channel(t)
                ch.log(d, log_time=t_ns)
                logged.append(ch)
            chans = tuple(logged)
        if last is None or t_ns - last[1] >= 1_000_000_000 or len(chans) > len(last[0]):
            produced[channel] = (chans, t_ns)
        now_ns[0] = t_ns
        u = outs[0][2] // 1000
        if u > bus_us[0]:
            bus_us[0] = u

    sub = bus.lc.subscribe(".*", on_msg)
    if sub is None:
        print(f"hhr-foxglove: cannot subscribe on {bus.url}", file=sys.stderr)
        return 2
    sub.set_queue_capacity(SUBSCRIPTION_QUEUE)
    # the scene's static entities (task lines, target mesh) before any message; a scene file the
    # rig's planner has not written yet is picked up when it appears
    for t, d, pub in conv.start(time.time_ns()):
        write(t, d, pub)
    pending_scene = Path(args.scene) if args.scene and scene is None else None
    if scene is not None:
        print(f"hhr-foxglove: scene {args.scene}", flush=True)
    next_time_ns = 0
    errors = 0
    try:
        while not proc.stopped:
            try:
                # wait for a message, then handle every one already queued before the periodic work
                # below: under CPU contention the process runs seldom, and then has many to catch up
                if bus.lc.handle_timeout(100) > 0:
                    for _ in range(1000):
                        if bus.lc.handle_timeout(0) <= 0:
                            break
                errors = 0
            except OSError:   # a signal interrupted liblcm's select(); a real fault repeats
                errors += 1
                if errors > 20:
                    raise
            now = now_ns[0]
            if pending_scene is not None and pending_scene.exists():
                try:
                    conv.set_scene(hscene.load(pending_scene))
                    for tp, d, pub in conv.start(time.time_ns()):
                        write(tp, d, pub)
                    print(f"hhr-foxglove: scene {pending_scene}", flush=True)
                except (OSError, ValueError) as e:   # half-written or bad: say so, keep serving the bus
                    status.message = f"scene {pending_scene}: {e}"
                    print(f"hhr-foxglove: {status.message}", file=sys.stderr, flush=True)
                pending_scene = None
            if now >= next_time_ns and now > 0:
                server.broadcast_time(now)          # receive time of the latest message: the messages' clock
                next_time_ns = now + 100_000_000
                status.counters["clients_channels"] = sum(1 for c in sink.channels.values() if c.has_sinks())
                for ch, n in conv.undecoded.items():
                    status.counters[f"undecoded:{ch}"] = n
                status.maybe_publish(bus_us[0])
    finally:
        if gate is not None:
            gate.stop()
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
