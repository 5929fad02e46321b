"""hhr-viewer: the AR view's server. Bridges the hhr LCM channels to browsers
over a WebSocket and serves the page (build/viewer/web, made by `make build`).

Open the printed URL in a browser on this machine, or, with --host 0.0.0.0,
in a headset's browser (WebXR immersive-ar needs HTTPS: give --cert/--key or
accept the generated self-signed certificate once). Listening beyond
localhost needs a token (--token SECRET, or --token auto to generate one);
browsers without it see everything but cannot start or stop trials.
"""
from __future__ import annotations

import asyncio
import os
import secrets
import signal
import ssl
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from hhr import config as hcfg
from hhr import process
from hhr.viewer import encode, scene as hscene
from hhr.viewer.certs import is_loopback, self_signed

REPO = Path(__file__).resolve().parents[3]


@dataclass
class ServerConfig:
    host: str = "127.0.0.1"       # localhost only; anything else needs a token and HTTPS
    port: int = 8765
    token: str = ""               # "" = generate one (localhost only); "auto" = generate one anywhere
    cert: str = ""                # PEM certificate for HTTPS ("" = plain HTTP on localhost, self-signed elsewhere)
    key: str = ""                 # PEM private key of cert
    web_dir: str = ""             # the built page ("" = build/viewer/web/dist in the repository)

    def validate(self):
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port: {self.port} is not a TCP port")
        if bool(self.cert) != bool(self.key):
            raise ValueError("cert and key: give both or neither")


@dataclass
class ViewerConfig:
    server: ServerConfig = field(default_factory=ServerConfig)
    # One frame per pose channel per client at most this often: 100 Hz is
    # above a headset's 60-90 Hz display, so the page always has a fresh pose
    # and the browser never parses the estimator's full 1 kHz.
    pose_hz: float = 100.0
    scene: str = ""               # scene JSON (hhr.viewer.scene); "" = none
    # channel -> kind (see hhr.viewer.encode.KINDS)
    channels: dict = field(default_factory=lambda: dict(encode.DEFAULT_CHANNELS))

    def validate(self):
        if not 0 < self.pose_hz <= 1000:
            raise ValueError(f"pose_hz: expected 0 < pose_hz <= 1000, got {self.pose_hz}")
        for ch, kind in self.channels.items():
            if kind not in encode.KINDS:
                raise ValueError(f"channels.{ch}: unknown kind {kind!r} (known: {', '.join(encode.KINDS)})")


def build_parser():
    p = process.parser("hhr-viewer", __doc__, set_example="pose_hz=60",
                       config_help="TOML config (default: built-in defaults; see config/viewer.toml)")
    p.add_argument("--host", help="address to listen on (default 127.0.0.1; others need --token)")
    p.add_argument("--port", type=int, help="TCP port (default 8765; 0 = any free port)")
    p.add_argument("--token", help="control token; 'auto' generates one (printed). Required beyond localhost")
    p.add_argument("--cert", help="PEM certificate for HTTPS")
    p.add_argument("--key", help="PEM private key for --cert")
    p.add_argument("--cert-dir", help="where a generated self-signed certificate is kept "
                                      "(default $XDG_CACHE_HOME/hhr/viewer or ~/.cache/hhr/viewer)")
    p.add_argument("--scene", help="scene JSON file: drawing lines, spray target mesh, trials (see hhr.viewer.scene)")
    p.add_argument("--example-scene", action="store_true",
                   help="serve the built-in example scene (hhr.viewer.scene.example_scene) when no --scene is given")
    p.add_argument("--web-dir", help="the built page (default build/viewer/web/dist)")
    return p


def main(argv=None, bus=None) -> int:
    return process.main("hhr-viewer", build_parser(), run, argv, bus)


def run(proc: process.Process, args) -> int:
    over = list(args.set)
    for name in ("host", "port", "token", "cert", "key", "web_dir"):
        v = getattr(args, name)
        if v is not None:
            over.append(f"server.{name}={v!r}" if isinstance(v, str) else f"server.{name}={v}")
    if args.scene is not None:
        over.append(f"scene={args.scene!r}")
    try:
        cfg = hcfg.load(ViewerConfig, args.config, over)
        scene = hscene.load(cfg.scene) if cfg.scene else (hscene.example_scene() if args.example_scene else None)
        if scene is not None and scene.get("lines") and scene.get("work_plane") and not scene.get("heatmap"):
            from hhr.viewer.heatmap import default_grid
            scene["heatmap"] = default_grid(scene)   # served with the scene: the page draws this grid
    except (hcfg.ConfigError, hscene.SceneError) as e:
        return proc.fail(str(e), process.EXIT_CONFIG_ERROR)
    s = cfg.server
    local = is_loopback(s.host)
    if not local and not s.token:
        return proc.fail(f"listening on {s.host} (beyond localhost) needs a token: "
                         f"give --token SECRET or --token auto", process.EXIT_CONFIG_ERROR)
    token = secrets.token_urlsafe(16) if s.token in ("", "auto") else s.token
    web_dir = Path(s.web_dir) if s.web_dir else REPO / "build" / "viewer" / "web" / "dist"
    if not (web_dir / "index.html").exists():
        return proc.fail(f"no page in {web_dir}: run `make build` (it bundles the page with npm)",
                         process.EXIT_CONFIG_ERROR)
    ssl_ctx = None
    fingerprint = None
    if s.cert or not local:
        cert, key = Path(s.cert), Path(s.key)
        if not s.cert:
            cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
            cert, key, fingerprint = self_signed(Path(args.cert_dir) if args.cert_dir else cache / "hhr" / "viewer",
                                                 s.host)
        ssl_ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
        try:
            ssl_ctx.load_cert_chain(cert, key)
        except (OSError, ssl.SSLError) as e:
            return proc.fail(f"cannot use certificate {cert} / key {key}: {e}", process.EXIT_CONFIG_ERROR)
    return asyncio.run(_serve(proc, cfg, args.lcm_url, token, web_dir, scene, ssl_ctx, fingerprint))


async def _serve(proc: process.Process, cfg: ViewerConfig, lcm_url, token, web_dir, scene, ssl_ctx,
                 fingerprint) -> int:
    from aiohttp import web

    from hhr.viewer.server import Bridge, make_app

    bus = proc.open_bus(lcm_url)
    status = proc.status(bus, "viewer")
    heat = None
    if scene is not None and scene.get("lines") and scene.get("heatmap"):
        from hhr.viewer.heatmap import LiveHeatmap
        try:
            heat = LiveHeatmap(scene)
        except ImportError as e:   # the octree extension is built by `make build`
            return proc.fail(f"no heatmap: {e}", process.EXIT_CONFIG_ERROR)
    try:
        bridge = Bridge(bus, cfg.channels, cfg.pose_hz, status, heatmap=heat)
        if heat is not None:
            bridge.send_heat()    # the whole task, before any progress
    except ValueError as e:
        return proc.fail(str(e), process.EXIT_CONFIG_ERROR)
    app = make_app(bridge, token, web_dir, scene)
    runner = web.AppRunner(app, access_log=None, handle_signals=False)
    await runner.setup()
    site = web.TCPSite(runner, cfg.server.host, cfg.server.port, ssl_context=ssl_ctx)
    try:
        await site.start()
    except OSError as e:
        await runner.cleanup()
        # said on RIG_STATUS too: a world waiting for the viewer (hhr-sim --wait-for) starts without it
        status.message = f"cannot listen on {cfg.server.host}:{cfg.server.port}: {e}"
        from hhr.msgs import process_status_t
        status.publish(time.time_ns() // 1000, process_status_t.STATE_FAILED)
        return proc.fail(status.message, process.EXIT_CONFIG_ERROR)
    port = runner.addresses[0][1]   # the bound port (--port 0 picks a free one)
    scheme = "https" if ssl_ctx else "http"
    shown = "127.0.0.1" if cfg.server.host in ("0.0.0.0", "::") else cfg.server.host
    print(f"hhr-viewer: serving {scheme}://{shown}:{port}/ (read-only) on {bus.url}", flush=True)
    print(f"hhr-viewer: control URL {scheme}://{shown}:{port}/?token={token}", flush=True)
    if fingerprint:
        print(f"hhr-viewer: self-signed certificate SHA-256 {fingerprint}", flush=True)

    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    failed: list[BaseException] = []

    def on_readable():
        try:
            bus.drain(0)
        except Exception as e:   # a handler bug: report and stop rather than spin
            failed.append(e)
            stop.set()
    loop.add_reader(bus.fileno(), on_readable)

    async def tick():
        """1 Hz: channel rates to every client and RIG_STATUS (stamped with bus time)."""
        while True:
            await asyncio.sleep(1.0)
            frame = bridge.rates_frame()
            for c in list(bridge.clients):
                if not c.ws.closed:
                    try:
                        await c.ws.send_str(frame)
                    except (ConnectionResetError, RuntimeError):
                        pass
            report()

    def report():
        status.counters["clients"] = len(bridge.clients)
        status.counters["bad_paint_frames"] = bridge.bad_frames
        for k, v in bridge.paint_counters().items():   # values, not increments (Counter.update adds)
            status.counters[k] = v
        for ch, n in bridge.counts.items():
            status.counters[f"in:{ch}"] = n
        status.publish(bridge.now_us())
    # the first report now, not a second from now: the viewer has subscribed (Bridge) and reads the
    # bus, and a simulator waiting for it (hhr-sim --wait-for viewer) starts its world on this
    report()
    ticker = asyncio.create_task(tick())
    await stop.wait()
    ticker.cancel()
    try:
        bus.drain(0)
        report()      # the last word: what it received and missed, up to the end
    except Exception as e:
        proc.say(f"final report failed: {e!r}")
    loop.remove_reader(bus.fileno())
    await runner.cleanup()
    if failed:
        return proc.fail(f"{failed[0]!r}", process.EXIT_BUS_ERROR)
    return 0


if __name__ == "__main__":
    sys.exit(main())
