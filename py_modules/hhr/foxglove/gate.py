"""The token gate in front of hhr-foxglove's server when it listens beyond localhost.

The Foxglove SDK's server has no hook to refuse a connection, so beyond
localhost it listens on 127.0.0.1 only and this gate (aiohttp, TLS) takes the
outside connections: one with the right token (``?token=`` or ``Authorization:
Bearer``, the same check as hhr-viewer's) is piped frame for frame to the SDK
server with the subprotocol the client asked for; any other is refused (403).
"""
from __future__ import annotations

import asyncio
import hmac
import os
import ssl
import threading
from collections.abc import Mapping
from pathlib import Path

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")


def token_of(query: Mapping[str, str], headers: Mapping[str, str]) -> str | None:
    """The token a request carries (query ``token`` or a Bearer header), or None."""
    given = query.get("token")
    auth = headers.get("Authorization", "")
    if auth.startswith("Bearer "):
        given = auth[7:]
    return given or None


class TokenGate:
    def __init__(self, host: str, port: int, upstream_port: int, token: str, cert: str | None = None,
                 key: str | None = None, cert_dir: str | None = None, counters=None):
        if not token:
            raise ValueError("the gate needs a token")
        self.host, self.port, self.upstream_port, self.token = host, port, upstream_port, token
        self.counters = counters
        self.fingerprint = None
        if cert:
            if not key:
                raise ValueError("--cert needs --key (the certificate's private key)")
            cert_p, key_p = Path(cert), Path(key)
        else:
            from hhr.viewer.certs import self_signed
            cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
            cert_p, key_p, self.fingerprint = self_signed(Path(cert_dir) if cert_dir else cache / "hhr" / "viewer",
                                                          host)
        self.ssl = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
        try:
            self.ssl.load_cert_chain(cert_p, key_p)
        except (OSError, ssl.SSLError) as e:
            raise ValueError(f"cannot use certificate {cert_p} / key {key_p}: {e}") from e
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner = None
        self._error: BaseException | None = None

    def _count(self, name: str):
        if self.counters is not None:
            self.counters.count(name)

    def _app(self):
        from aiohttp import WSMsgType, web

        async def handler(req: web.Request):
            given = token_of(req.query, req.headers)
            if given is None or not hmac.compare_digest(given.encode(), self.token.encode()):
                self._count("ws_refused")
                raise web.HTTPForbidden(text="hhr-foxglove: a connection beyond localhost needs the token "
                                             "(?token=SECRET)\n")
            ws = web.WebSocketResponse(protocols=SUBPROTOCOLS, max_msg_size=0, autoping=True)
            await ws.prepare(req)
            self._count("ws_clients")
            import aiohttp
            async with aiohttp.ClientSession() as s:
                try:
                    up = await s.ws_connect(f"ws://127.0.0.1:{self.upstream_port}/",
                                            protocols=[ws.ws_protocol] if ws.ws_protocol else (),
                                            max_msg_size=0)
                except aiohttp.ClientError:
                    await ws.close(code=1011, message=b"upstream unavailable")
                    return ws

                async def pipe(a, b):
                    async for msg in a:
                        if msg.type == WSMsgType.TEXT:
                            await b.send_str(msg.data)
                        elif msg.type == WSMsgType.BINARY:
                            await b.send_bytes(msg.data)
                        else:
                            break
                    await b.close()
                await asyncio.gather(pipe(ws, up), pipe(up, ws), return_exceptions=True)
            return ws

        app = web.Application()
        app.router.add_get("/", handler)
        return app

    def start(self):
        """Listen (raises OSError if the address is taken); serves from a background thread."""
        from aiohttp import web
        started = threading.Event()

        async def setup():
            self._runner = web.AppRunner(self._app(), access_log=None, handle_signals=False)
            await self._runner.setup()
            site = web.TCPSite(self._runner, self.host, self.port, ssl_context=self.ssl)
            await site.start()
            self.port = self._runner.addresses[0][1]

        def run():
            self._loop = asyncio.new_event_loop()
            try:
                self._loop.run_until_complete(setup())
            except BaseException as e:
                self._error = e
                started.set()
                return
            started.set()
            self._loop.run_forever()
            self._loop.run_until_complete(self._runner.cleanup())

        self._thread = threading.Thread(target=run, name="foxglove-gate", daemon=True)
        self._thread.start()
        started.wait(30)
        if self._error is not None:
            raise self._error

    def stop(self):
        if self._loop is not None and self._loop.is_running():
            self._loop.call_soon_threadsafe(self._loop.stop)
        if self._thread is not None:
            self._thread.join(5)
