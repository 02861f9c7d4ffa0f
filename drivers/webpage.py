"""A small web server on its own thread, for live pages (aiohttp).

The live pages — the mission's (:mod:`mission.web`, ``diverid run --web``)
and the simulator's (``diverid sim --web``) — each give their routes; this
runs them on an asyncio loop of its own, beside a mission or a simulator
that keeps its own thread and clock, and stops them on :meth:`PageServer.close`.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable


class PageServer:
    """Serves aiohttp routes on ``host:port`` from a background thread.

    Args:
        routes: ``add_routes`` of an ``aiohttp.web.Application`` (called with it).
        host, port: where to listen (port 0: any free one, see :attr:`port`).
    """

    def __init__(self, routes: Callable, host: str, port: int):
        self.routes = routes
        self.host = host
        self.port = port
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: OSError | None = None

    def start(self, timeout: float = 30.0) -> None:
        """Start serving; returns once listening.

        Raises:
            OSError: the address cannot be listened on.
        """
        self._thread = threading.Thread(target=self._serve, name=f"web:{self.port}", daemon=True)
        self._thread.start()
        self._ready.wait(timeout)
        if self._error is not None:
            raise self._error

    @property
    def url(self) -> str:
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::", "") else self.host
        return f"http://{host}:{self.port}/"

    def close(self) -> None:
        loop = self._loop
        if loop is not None and loop.is_running():
            loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(timeout=10)

    def _serve(self) -> None:
        from aiohttp import web

        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        app = web.Application()
        self.routes(app)
        runner = web.AppRunner(app, access_log=None)
        try:
            loop.run_until_complete(runner.setup())
            site = web.TCPSite(runner, self.host, self.port)
            loop.run_until_complete(site.start())
            self.port = runner.addresses[0][1]
        except OSError as exc:
            loop.run_until_complete(runner.cleanup())
            loop.close()
            self._error = exc
            self._ready.set()
            return
        self._loop = loop
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(runner.cleanup())
            loop.close()


def parse_address(text: str, default_host: str = "0.0.0.0") -> tuple[str, int]:
    """``[HOST]:PORT`` or ``PORT`` → ``(host, port)``; ``:8080`` listens on every interface.

    Raises:
        ValueError: not an address with a port in 0..65535.
    """
    host, sep, port_text = str(text).strip().rpartition(":")
    if not sep:
        host = ""
    host = host.strip("[]") or default_host
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise ValueError(f"found {text!r}, expected [HOST]:PORT with a port in 0..65535 "
                         "(e.g. :8080 or 127.0.0.1:8080)")
    return host, port
