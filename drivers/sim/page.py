"""The simulator's live page: ``diverid sim --web [HOST:]PORT``.

What a ground station would see of the simulated BlueROV2, in a browser:
mode, armed or not, the GCS link, the true position (NED: north, east,
depth), heading and speed, the track from above, and the simulator's events
(arming, mode changes, failsafes). It reads the autopilot's state from the
simulator's own thread (plain attribute reads) and never commands it: the
vehicle is flown over MAVLink, as a real one is.
"""

from __future__ import annotations

import math
import threading
from collections import deque

from ..webpage import PageServer

#: Events kept for the page's log tail.
EVENTS_KEEP = 200

PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>diverid sim</title>
<style>
 body { font-family: system-ui, sans-serif; background: #10161d; color: #e6edf3; margin: 1em; }
 dl { display: grid; grid-template-columns: auto 1fr; gap: .2em 1em; }
 dt { color: #9fb3c8; } #armed.yes { color: #ff7043; font-weight: bold; }
 canvas { background: #0d1217; border-radius: 4px; width: 420px; height: 420px; }
 pre { font-size: .85em; height: 200px; overflow-y: auto; background: #1b2430; padding: .5em; }
</style></head><body>
<h1 id="title">diverid sim</h1>
<dl>
 <dt>mode</dt><dd id="mode">-</dd><dt>armed</dt><dd id="armed">-</dd>
 <dt>GCS</dt><dd id="gcs">-</dd><dt>north, east, depth</dt><dd id="position">-</dd>
 <dt>heading</dt><dd id="heading">-</dd><dt>speed</dt><dd id="speed">-</dd>
 <dt>time</dt><dd id="time">-</dd>
</dl>
<canvas id="track" width="420" height="420"></canvas>
<h2>Events</h2><pre id="events"></pre>
<script>
"use strict";
const sim = window.sim = { status: null, track: [], eventsAfter: 0, updates: 0 };
const $ = (id) => document.getElementById(id);
function draw() {
  const c = $("track"), g = c.getContext("2d"), w = c.width, h = c.height;
  g.clearRect(0, 0, w, h);
  if (!sim.track.length) return;
  const span = Math.max(5, ...sim.track.map(([n, e]) => Math.max(Math.abs(n), Math.abs(e)))) * 1.2;
  const px = (e) => w / 2 + e / span * w / 2, py = (n) => h / 2 - n / span * h / 2;
  g.strokeStyle = "#4fc3f7"; g.lineWidth = 2; g.beginPath();
  sim.track.forEach(([n, e], i) => (i ? g.lineTo(px(e), py(n)) : g.moveTo(px(e), py(n))));
  g.stroke();
  const [n, e, yaw] = sim.track[sim.track.length - 1];
  g.fillStyle = "#ffd54f"; g.beginPath();
  g.moveTo(px(e) + 10 * Math.sin(yaw), py(n) - 10 * Math.cos(yaw));
  g.lineTo(px(e) + 6 * Math.sin(yaw + 2.5), py(n) - 6 * Math.cos(yaw + 2.5));
  g.lineTo(px(e) + 6 * Math.sin(yaw - 2.5), py(n) - 6 * Math.cos(yaw - 2.5)); g.fill();
  g.fillStyle = "#9fb3c8"; g.fillText("N", w / 2 - 3, 12); g.fillText(span.toFixed(0) + " m", w - 40, h - 6);
}
async function poll() {
  try {
    const s = await (await fetch("/api/status?events=" + sim.eventsAfter)).json();
    sim.status = s; sim.updates += 1;
    $("title").textContent = `diverid sim: simulated ArduSub BlueROV2, system ${s.system_id}`;
    $("mode").textContent = s.mode;
    $("armed").textContent = s.armed ? "ARMED" : "disarmed"; $("armed").className = s.armed ? "yes" : "";
    $("gcs").textContent = s.gcs_age == null ? "not heard" : `heard ${s.gcs_age.toFixed(1)} s ago`;
    $("position").textContent = `${s.north.toFixed(2)} m, ${s.east.toFixed(2)} m, ${s.depth.toFixed(2)} m`;
    $("heading").textContent = `${s.heading_deg.toFixed(1)} deg`;
    $("speed").textContent = `${s.speed.toFixed(2)} m/s`;
    $("time").textContent = `${s.time.toFixed(1)} s`;
    sim.track.push([s.north, s.east, s.heading_deg * Math.PI / 180]);
    for (const [seq, t, text] of s.events) { $("events").textContent += `${t.toFixed(1).padStart(7)}  ${text}\\n`; sim.eventsAfter = seq; }
    draw();
    document.body.dataset.ready = "true";
  } catch (error) { $("time").textContent = "connection lost"; }
  setTimeout(poll, 500);
}
poll();
</script></body></html>
"""


class SimulatorPage:
    """Serves the simulator's page (module docstring).

    Args:
        autopilot: the :class:`drivers.sim.autopilot.SimulatedAutopilot`.
        host, port: where to listen (port 0: any free one).
    """

    def __init__(self, autopilot, host: str, port: int):
        self.autopilot = autopilot
        self._start = autopilot.clock.now()
        self._events: deque = deque(maxlen=EVENTS_KEEP)
        self._seq = 0
        self._lock = threading.Lock()
        self.server = PageServer(self._routes, host, port)

    def event(self, text: str) -> None:
        """One simulator event (its ``on_event``) for the page's log tail."""
        with self._lock:
            self._seq += 1
            self._events.append([self._seq, self.autopilot.clock.now() - self._start, text])

    def start(self) -> None:
        """Raises OSError when the address cannot be listened on."""
        self.server.start()

    @property
    def url(self) -> str:
        return self.server.url

    def close(self) -> None:
        self.server.close()

    def status(self, events_after: int = 0) -> dict:
        ap = self.autopilot
        state = ap.state
        now = ap.clock.now()
        heard = getattr(ap, "gcs_heartbeat_at", None)
        with self._lock:
            events = [e for e in self._events if e[0] > events_after]
        return {"system_id": ap.system_id, "mode": ap.mode, "armed": bool(ap.armed),
                "gcs_age": now - heard if heard is not None else None,
                "north": state.x, "east": state.y, "depth": state.z,
                "heading_deg": math.degrees(state.yaw), "speed": math.hypot(state.u, state.v),
                "time": now - self._start, "events": events}

    def _routes(self, app) -> None:
        from aiohttp import web

        async def index(request):
            return web.Response(text=PAGE, content_type="text/html")

        async def status(request):
            try:
                after = int(request.query.get("events", 0))
            except ValueError:
                return web.json_response({"error": "events must be an integer"}, status=400)
            return web.json_response(self.status(after))

        app.add_routes([web.get("/", index), web.get("/api/status", status)])
