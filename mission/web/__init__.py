"""The live mission page: ``diverid run FILE --web [HOST:]PORT``.

An aiohttp server on its own thread serves one page (``static/index.html``)
that polls the mission and shows it as it runs: the state and the mission's
diagram with the active state lit (Graphviz's SVG of :func:`mission.graph.to_dot`;
the Mermaid text of :func:`mission.graph.to_mermaid` when Graphviz is not
installed), the camera view with skeletons and track identities (camera
backends), the DRP distance and the identification confidence over time,
the log's tail, and buttons for the operator's commands — the same
:class:`mission.operator.OperatorDesk` the MAVLink link uses, so each is
carried out on the engine's thread and logged with its sender (``web ADDRESS``).

Endpoints: ``GET /`` the page; ``GET /api/status?log=N&series=M`` the state,
log lines after N and series points after M (JSON); ``GET /diagram`` the
diagram (SVG, or Mermaid text); ``GET /camera.jpg`` the latest annotated
frame (404 before the first); ``POST /api/command`` ``{"command": "pause" |
"resume" | "abort" | "target" | "skip", "target": LABEL}`` → ``{"result":
"ACCEPTED" | "DENIED" | ..., "message": ...}``.
"""

from __future__ import annotations

import asyncio
import math
import shutil
import subprocess
import threading
from collections import deque
from pathlib import Path

from drivers.webpage import PageServer
from perception.errors import InputError

from ..graph import to_dot, to_mermaid
from ..operator import COMMANDS, OperatorDesk
from ..recording import summary_line

STATIC = Path(__file__).resolve().parent / "static"
#: Mission-Hz of the distance series on the page.
SERIES_RATE_HZ = 5.0
#: Points and log lines kept for the page (older ones drop off).
SERIES_KEEP = 3000
LOG_KEEP = 500
#: Seconds a command waits for the engine's thread before the page is told it did not run.
COMMAND_TIMEOUT_S = 5.0
#: Seconds the page stays up after the mission's end, so an open page shows how it ended.
LINGER_S = 3.0


def diagram(spec) -> tuple[str, str]:
    """``(content_type, text)`` of the mission's diagram: SVG via Graphviz, else Mermaid."""
    dot = shutil.which("dot")
    if dot is not None:
        proc = subprocess.run([dot, "-Tsvg"], input=to_dot(spec).encode(), capture_output=True,
                              timeout=60)
        if proc.returncode == 0:
            return "image/svg+xml", proc.stdout.decode()
    return "text/plain", to_mermaid(spec)


class MissionPage:
    """Serves the live page of one mission (module docstring).

    Args:
        spec: the mission.
        desk: carries out the buttons' commands.
        host, port: where to listen (port 0: any free one, see :attr:`port`).
    """

    def __init__(self, spec, desk: OperatorDesk, host: str, port: int):
        self.spec = spec
        self.desk = desk
        self.host = host
        self.port = port
        self._lock = threading.Lock()
        self._status = {"mission": spec.name, "framework": spec.framework, "state": spec.initial,
                        "paused": False, "finished": False, "outcome": None, "target": None,
                        "elapsed": 0.0, "identity": None, "distance": None, "labels": [],
                        "commands": list(COMMANDS)}
        self._log: deque = deque(maxlen=LOG_KEEP)
        self._log_seq = 0
        self._series: deque = deque(maxlen=SERIES_KEEP)
        self._series_seq = 0
        self._next_sample = 0.0
        self._jpeg: bytes | None = None
        self._frames = 0
        self._diagram = diagram(spec)
        self._server = PageServer(self._routes, host, port)
        self._polled = False
        self._end_shown = threading.Event()

    # ------------------------------------------------------------------ feeds (engine thread)
    def on_record(self, record: dict) -> None:
        event = record.get("event")
        with self._lock:
            if event != "sample":  # the samples are the charts, not the log's tail
                self._log_seq += 1
                self._log.append([self._log_seq, record.get("t"), event, summary_line(record)])
            status = self._status
            if event == "start":
                status["target"] = record.get("target")
            elif event == "transition":
                status["state"] = record.get("to")
            elif event == "target":
                status["target"] = record.get("target")
            elif event == "pause":
                status["paused"] = True
            elif event == "resume":
                status["paused"] = False
            elif event == "identity":
                status["identity"] = {k: record.get(k) for k in
                                      ("diver", "label", "confidence", "novelty", "is_target")}
                confidence = record.get("confidence")
                if confidence is not None:
                    self._add_point(record.get("t"), None, confidence)
            elif event in ("conclusion", "abort"):
                status["finished"] = True
                status["outcome"] = record.get("outcome")

    def on_tick(self, ctx, paused: bool = False) -> None:
        with self._lock:
            status = self._status
            status.update(state=ctx.state, elapsed=ctx.elapsed, paused=paused,
                          target=ctx.target or ctx.target_request)
            drp = ctx.drp
            status["distance"] = drp.distance if drp is not None and \
                math.isfinite(drp.distance) else None
            if not status["labels"]:
                status["labels"] = self.desk.labels()
            if ctx.elapsed + 1e-9 >= self._next_sample:
                self._next_sample = ctx.elapsed + 1.0 / SERIES_RATE_HZ
                self._add_point(ctx.elapsed, status["distance"], None)

    def write(self, image, index=None) -> None:
        """An annotated camera frame (BGR) for the page's camera view."""
        import cv2

        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 75])
        if ok:
            with self._lock:
                self._jpeg = jpeg.tobytes()
                self._frames += 1

    def _add_point(self, t, distance, confidence) -> None:
        self._series_seq += 1
        self._series.append([self._series_seq, t, distance, confidence])

    # ------------------------------------------------------------------ server
    def start(self) -> None:
        """Start serving (returns once listening).

        Raises:
            InputError: the address cannot be listened on.
        """
        try:
            self._server.start()
        except OSError as exc:
            raise InputError(f"found {self.host}:{self.port}, which cannot be listened on "
                             f"({exc})", "--web") from None
        self.port = self._server.port

    @property
    def url(self) -> str:
        return self._server.url

    def close(self) -> None:
        """Stop serving, once a page that was following the mission has seen its end
        (at most :data:`LINGER_S` later)."""
        if self._polled and self._status["finished"]:
            self._end_shown.wait(LINGER_S)
        self._server.close()

    def _routes(self, app) -> None:
        from aiohttp import web

        app.add_routes([web.get("/", self._index), web.get("/api/status", self._api_status),
                        web.get("/diagram", self._api_diagram), web.get("/camera.jpg", self._camera),
                        web.post("/api/command", self._command),
                        web.static("/static", STATIC)])

    async def _index(self, request):
        from aiohttp import web
        return web.FileResponse(STATIC / "index.html")

    async def _api_status(self, request):
        from aiohttp import web
        try:
            log_after = int(request.query.get("log", 0))
            series_after = int(request.query.get("series", 0))
        except ValueError:
            return web.json_response({"error": "log and series must be integers"}, status=400)
        with self._lock:
            body = {**self._status, "frames": self._frames,
                    "log": [line for line in self._log if line[0] > log_after],
                    "series": [p for p in self._series if p[0] > series_after]}
            self._polled = True
            if self._status["finished"]:
                self._end_shown.set()
        return web.json_response(body)

    async def _api_diagram(self, request):
        from aiohttp import web
        content_type, text = self._diagram
        return web.Response(text=text, content_type=content_type)

    async def _camera(self, request):
        from aiohttp import web
        with self._lock:
            jpeg = self._jpeg
        if jpeg is None:
            return web.Response(status=404, text="no camera frame yet (camera backends only)")
        return web.Response(body=jpeg, content_type="image/jpeg",
                            headers={"Cache-Control": "no-store"})

    async def _command(self, request):
        from aiohttp import web
        try:
            body = await request.json()
        except ValueError:
            body = None
        if not isinstance(body, dict) or body.get("command") not in COMMANDS:
            return web.json_response({"result": "DENIED", "message": "expected JSON "
                                      f"{{\"command\": one of {', '.join(COMMANDS)}}}"}, status=400)
        with self._lock:
            finished = self._status["finished"]
        if finished:  # nobody ticks to carry it out any more
            return web.json_response({"result": "DENIED", "message": "the mission has ended"})
        future = self.desk.submit(body["command"], body.get("target"), f"web {request.remote}")
        try:
            reply = await asyncio.wait_for(asyncio.wrap_future(future), COMMAND_TIMEOUT_S)
        except asyncio.TimeoutError:
            return web.json_response({"result": "TIMEOUT", "message": "the mission did not take "
                                      "the command (it is not ticking)"}, status=503)
        return web.json_response({"result": reply.result_name, "message": reply.text})
