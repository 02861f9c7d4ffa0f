"""Standard recordings: the mission as an MCAP file (and a live Foxglove server).

Every ``diverid run`` writes, beside its JSON Lines log, an MCAP file that
Foxglove, PlotJuggler and the ``mcap`` tools open, with Foxglove's
well-known schemas where one exists (encoded by the Foxglove SDK, protobuf)
and JSON channels for what is the mission's own:

==========================  =========================  =====================================
topic                       schema                     what
==========================  =========================  =====================================
``/tf``                     foxglove.FrameTransform    ``ned`` → ``vehicle`` (the vehicle's
                                                       pose) and ``vehicle`` → ``camera``
``/scene``                  foxglove.SceneUpdate       the vehicle (a box in ``vehicle``),
                                                       the tracked diver where the DRP puts
                                                       it and, in a simulator, every diver's
                                                       true place (in ``ned``)
``/camera/annotated``       foxglove.CompressedImage   camera frames with skeletons, filter
                                                       verdicts, DRP and identity drawn
                                                       (camera backends only)
``/log``                    foxglove.Log               every log record as one line
``/mission/state``          diverid.MissionState       state, outcome, target, paused
``/mission/identity``       diverid.Identity           every identification decision
``/mission/drp``            diverid.DRP                distance, bearing, elevation, track
``/mission/records``        diverid.LogRecord          every JSON Lines record, unchanged
==========================  =========================  =====================================

Frames: ``ned`` is the vehicle's local frame as ArduSub reports it in
LOCAL_POSITION_NED (x north, y east, z down, metres from the EKF origin);
``vehicle`` is the body frame FRD (x forward, y right, z down), rotated from
``ned`` by the ATTITUDE roll, pitch, yaw (Z-Y-X); ``camera`` is the forward
camera on the vehicle (optical frame: x right, y down, z forward).

Times: every message's log time is **mission time** (nanoseconds since the
mission started on its clock, as the JSON Lines ``t``), so a simulated
mission's recording is a pure function of its YAML and seed, like its log.

The same channels can be served live to Foxglove over its WebSocket
protocol (``diverid run --foxglove [HOST:]PORT``, the Foxglove SDK's server).

The recorder is fed by the engine: :meth:`MissionRecorder.on_record` is a
log listener (``Engine.add_listener``), :meth:`MissionRecorder.on_tick` is
called after each tick (poses at ``pose_rate`` mission-Hz), and
:meth:`MissionRecorder.write` takes annotated camera frames (it has the
``write``/``close`` of :class:`perception.annotate.AnnotatedWriter`).
"""

from __future__ import annotations

import json
import math
import threading
from pathlib import Path
from typing import Any

import numpy as np

#: Mission-Hz of the vehicle and diver poses in the recording.
POSE_RATE_HZ = 10.0
#: JPEG quality of the recorded camera frames.
JPEG_QUALITY = 80
#: BlueROV2 hull, metres (length, width, height), drawn as the vehicle's box.
VEHICLE_SIZE = (0.457, 0.338, 0.254)

#: JSON schemas of the mission's own channels (name → schema).
JSON_SCHEMAS: dict[str, dict] = {
    "diverid.MissionState": {
        "type": "object", "title": "diverid.MissionState",
        "properties": {"t": {"type": "number", "description": "mission seconds"},
                       "state": {"type": "string"}, "previous": {"type": ["string", "null"]},
                       "outcome": {"type": ["string", "null"]},
                       "target": {"type": ["string", "null"]}, "paused": {"type": "boolean"},
                       "event": {"type": "string"}}},
    "diverid.Identity": {
        "type": "object", "title": "diverid.Identity",
        "properties": {"t": {"type": "number"}, "diver": {"type": "string"},
                       "label": {"type": ["string", "null"]}, "confidence": {"type": "number"},
                       "novelty": {"type": ["number", "null"]},
                       "target": {"type": ["string", "null"]}, "is_target": {"type": "boolean"},
                       "track": {"type": ["string", "null"]}}},
    "diverid.DRP": {
        "type": "object", "title": "diverid.DRP",
        "properties": {"t": {"type": "number"},
                       "distance": {"type": "number", "description": "m"},
                       "bearing": {"type": "number", "description": "rad, right positive"},
                       "elevation": {"type": "number", "description": "rad, up positive"},
                       "track": {"type": ["string", "null"]}}},
    "diverid.LogRecord": {
        "type": "object", "title": "diverid.LogRecord",
        "description": "one record of the mission's JSON Lines log (README: The mission log)",
        "properties": {"event": {"type": "string"}, "t": {"type": "number"}},
        "required": ["event", "t"]},
}


def _ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


def _quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the Z-Y-X (yaw, pitch, roll) rotation."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def _finite(*values) -> bool:
    return all(v is not None and math.isfinite(v) for v in values)


def summary_line(record: dict) -> str:
    """One human-readable line for a log record (``/log``, the web page's log tail)."""
    fields = {k: v for k, v in record.items() if k not in ("event", "t")}
    event = record.get("event", "?")
    if event == "transition":
        return f"{record.get('from')} -> {record.get('to')} ({record.get('outcome')})"
    if event == "identity":
        conf = record.get("confidence")
        return (f"{record.get('diver')} identified as {record.get('label') or 'unknown'}"
                f" ({conf:.2f})" if conf is not None else "")
    if "message" in fields:
        return f"{event}: {fields['message']}"
    if "reason" in fields:
        return f"{event}: {fields['reason']}"
    text = json.dumps(fields, separators=(",", ":"), default=str)
    return f"{event} {text[:300]}"


def _level(event: str):
    from foxglove.messages import LogLevel
    if event in ("abort",):
        return LogLevel.Error
    if event in ("vehicle", "listener", "operator"):
        return LogLevel.Warning
    return LogLevel.Info


class MissionRecorder:
    """Writes a mission to MCAP (and optionally serves it live to Foxglove).

    Args:
        path: the ``.mcap`` file (its folder is created; an existing file is replaced).
        foxglove: ``(host, port)`` of a live Foxglove WebSocket server with the
            same channels, or None.
        pose_rate: mission-Hz of the poses and DRP.

    Raises:
        OSError: the file cannot be created.
    """

    def __init__(self, path: str | Path, *, foxglove: tuple[str, int] | None = None,
                 pose_rate: float = POSE_RATE_HZ):
        import foxglove as fox
        from foxglove import channels

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()  # frames may come from a camera thread
        self.context = fox.Context()
        self._writer = fox.open_mcap(self.path, allow_overwrite=True, context=self.context)
        self.server = None
        if foxglove is not None:
            host, port = foxglove
            try:
                self.server = fox.start_server(name="diverid", host=host, port=port,
                                               context=self.context)
            except BaseException:
                self._writer.close()
                self.path.unlink(missing_ok=True)  # nothing was recorded: no file
                raise
        ctx = self.context
        self._tf = channels.FrameTransformChannel("/tf", context=ctx)
        self._scene = channels.SceneUpdateChannel("/scene", context=ctx)
        self._camera = channels.CompressedImageChannel("/camera/annotated", context=ctx)
        self._log = channels.LogChannel("/log", context=ctx)
        self._json = {topic: fox.Channel(topic, schema=fox.Schema(
            name=name, encoding="jsonschema", data=json.dumps(JSON_SCHEMAS[name]).encode()),
            message_encoding="json", context=ctx)
            for topic, name in (("/mission/state", "diverid.MissionState"),
                                ("/mission/identity", "diverid.Identity"),
                                ("/mission/drp", "diverid.DRP"),
                                ("/mission/records", "diverid.LogRecord"))}
        self.pose_period = 1.0 / pose_rate
        self._next_pose: float = 0.0
        self._t = 0.0
        self._state: str | None = None
        self._target: str | None = None
        self._paused = False
        self._identity: str | None = None
        self._truth: list[dict] = []
        self.frames = 0
        self.records = 0
        self.closed = False

    @property
    def port(self) -> int | None:
        """The live server's port (the one bound, when 0 was asked)."""
        return self.server.port if self.server is not None else None

    # ------------------------------------------------------------------ feeds
    def on_record(self, record: dict) -> None:
        """A log listener: every record goes to ``/mission/records`` and ``/log``;
        transitions, pauses and the conclusion to ``/mission/state``; decisions
        to ``/mission/identity``; the simulator's truth to ``/scene``."""
        from foxglove.messages import Log, Timestamp

        if self.closed:
            return
        event, t = record.get("event", ""), float(record.get("t") or 0.0)
        with self._lock:
            self.records += 1
            self._t = max(self._t, t)
            ns = _ns(t)
            self._json["/mission/records"].log(record, log_time=ns)
            self._log.log(Log(timestamp=Timestamp(sec=ns // 10**9, nsec=ns % 10**9),
                              level=_level(event), message=summary_line(record),
                              name=f"diverid.{event}"), log_time=ns)
            state_change = None
            if event == "start":
                self._state, self._target = record.get("initial"), record.get("target")
                state_change = {"previous": None, "outcome": None}
            elif event == "transition":
                self._state = record.get("to")
                state_change = {"previous": record.get("from"), "outcome": record.get("outcome")}
            elif event in ("pause", "resume"):
                self._paused = event == "pause"
                state_change = {"previous": self._state, "outcome": None}
            elif event in ("conclusion", "abort"):
                state_change = {"previous": self._state, "outcome": record.get("outcome")}
            elif event == "target":
                self._target = record.get("target")
            elif event == "identity":
                self._identity = record.get("label") or "unknown"
                self._json["/mission/identity"].log(
                    {k: record.get(k) for k in ("t", "diver", "label", "confidence", "novelty",
                                                "target", "is_target", "track")}, log_time=ns)
            elif event == "world":
                self._truth = [d for d in record.get("divers") or [] if d.get("position")]
            if state_change is not None:
                self._json["/mission/state"].log(
                    {"t": t, "event": event, "state": self._state, "target": self._target,
                     "paused": self._paused, **state_change}, log_time=ns)

    def on_tick(self, ctx) -> None:
        """After each engine tick: the vehicle's pose, the tracked diver and the
        DRP, at most at ``pose_rate`` (mission time)."""
        if self.closed or ctx.elapsed + 1e-9 < self._next_pose:
            return
        self._next_pose = ctx.elapsed + self.pose_period
        with self._lock:
            self._t = max(self._t, ctx.elapsed)
            self._pose(ctx)

    def write(self, image: np.ndarray, index: int | None = None) -> None:
        """One annotated camera frame (BGR), as JPEG on ``/camera/annotated``."""
        import cv2
        from foxglove.messages import CompressedImage, Timestamp

        if self.closed:
            return
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            return
        with self._lock:
            ns = _ns(self._t)
            self._camera.log(CompressedImage(timestamp=Timestamp(sec=ns // 10**9, nsec=ns % 10**9),
                                             frame_id="camera", data=jpeg.tobytes(), format="jpeg"),
                             log_time=ns)
            self.frames += 1

    def close(self) -> None:
        """Finish the file (its summary and index) and stop the live server; a
        recorder that never got a record (the run stopped before its start, on
        bad input) leaves no file."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.close()
                if self.records == 0:
                    self.path.unlink(missing_ok=True)
            finally:
                if self.server is not None:
                    self.server.stop()

    # ------------------------------------------------------------------ internals
    def _pose(self, ctx) -> None:
        from foxglove.messages import (Color, CubePrimitive, FrameTransform, Pose, Quaternion,
                                       SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive,
                                       Timestamp, Vector3)

        ns = _ns(ctx.elapsed)
        stamp = Timestamp(sec=ns // 10**9, nsec=ns % 10**9)
        tel = ctx.telemetry or ctx.vehicle.telemetry
        position = tel.position if tel is not None and tel.position is not None else None
        north, east, down = (position if position is not None and _finite(*position)
                             else (0.0, 0.0, tel.depth if tel is not None and _finite(tel.depth)
                                   else 0.0))
        roll, pitch, yaw = ((tel.roll, tel.pitch, tel.yaw) if tel is not None else (0, 0, 0))
        roll, pitch, yaw = (v if _finite(v) else 0.0 for v in (roll, pitch, yaw))
        qx, qy, qz, qw = _quaternion(roll, pitch, yaw)
        self._tf.log(FrameTransform(timestamp=stamp, parent_frame_id="ned", child_frame_id="vehicle",
                                    translation=Vector3(x=north, y=east, z=down),
                                    rotation=Quaternion(x=qx, y=qy, z=qz, w=qw)), log_time=ns)
        # Forward camera, optical frame (x right, y down, z forward) from FRD.
        self._tf.log(FrameTransform(timestamp=stamp, parent_frame_id="vehicle",
                                    child_frame_id="camera",
                                    translation=Vector3(x=VEHICLE_SIZE[0] / 2, y=0.0, z=0.0),
                                    rotation=Quaternion(x=0.5, y=0.5, z=0.5, w=0.5)), log_time=ns)
        identity = Pose(position=Vector3(x=0, y=0, z=0), orientation=Quaternion(x=0, y=0, z=0, w=1))

        def at(x, y, z) -> Pose:
            return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=0, y=0, z=0, w=1))

        entities = [SceneEntity(
            timestamp=stamp, frame_id="vehicle", id="vehicle", frame_locked=True,
            cubes=[CubePrimitive(pose=identity, size=Vector3(x=VEHICLE_SIZE[0], y=VEHICLE_SIZE[1],
                                                             z=VEHICLE_SIZE[2]),
                                 color=Color(r=0.95, g=0.75, b=0.1, a=0.9))],
            texts=[TextPrimitive(pose=at(0, 0, -0.4), billboard=True, font_size=14,
                                 scale_invariant=True, color=Color(r=1, g=1, b=1, a=1),
                                 text=f"{ctx.state}{' (paused)' if self._paused else ''}")])]
        drp = ctx.drp
        if drp is not None and _finite(drp.distance, drp.bearing, drp.elevation):
            horizontal = drp.distance * math.cos(drp.elevation)
            heading = yaw + drp.bearing
            dn, de = horizontal * math.cos(heading), horizontal * math.sin(heading)
            dd = -drp.distance * math.sin(drp.elevation)
            label = f"tracked {drp.track or ''}".strip()
            if self._identity is not None:
                label += f": {self._identity}"
            entities.append(SceneEntity(
                timestamp=stamp, frame_id="ned", id="tracked_diver",
                spheres=[SpherePrimitive(pose=at(north + dn, east + de, down + dd),
                                         size=Vector3(x=0.5, y=0.5, z=1.7),
                                         color=Color(r=0.1, g=0.8, b=0.3, a=0.8))],
                texts=[TextPrimitive(pose=at(north + dn, east + de, down + dd - 1.1),
                                     billboard=True, font_size=14, scale_invariant=True,
                                     color=Color(r=1, g=1, b=1, a=1), text=label)]))
            self._json["/mission/drp"].log({"t": ctx.elapsed, "distance": drp.distance,
                                            "bearing": drp.bearing, "elevation": drp.elevation,
                                            "track": drp.track}, log_time=ns)
        for i, diver in enumerate(self._truth):
            n, e, d = (float(v) for v in diver["position"][:3])
            entities.append(SceneEntity(
                timestamp=stamp, frame_id="ned", id=f"truth_{i}",
                spheres=[SpherePrimitive(pose=at(n, e, d), size=Vector3(x=0.4, y=0.4, z=1.6),
                                         color=Color(r=0.3, g=0.5, b=1.0, a=0.35))],
                texts=[TextPrimitive(pose=at(n, e, d - 1.0), billboard=True, font_size=12,
                                     scale_invariant=True, color=Color(r=0.7, g=0.8, b=1, a=1),
                                     text=f"truth: {diver.get('label')}")]))
        self._scene.log(SceneUpdate(entities=entities), log_time=ns)


def default_path(log_path: str | Path) -> Path:
    """The recording beside a log: ``runs/x.jsonl`` → ``runs/x.mcap``."""
    return Path(log_path).with_suffix(".mcap")


def read_channels(path: str | Path) -> dict[str, dict[str, Any]]:
    """``topic → {schema, schema_encoding, message_encoding, messages}`` of an MCAP file
    (with the ``mcap`` reader; what the tests and ``diverid`` users check a recording with)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise ValueError(f"{path}: no MCAP summary (the file was not closed)")
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out = {}
    for cid, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        out[channel.topic] = {"schema": schema.name if schema else None,
                              "schema_encoding": schema.encoding if schema else None,
                              "message_encoding": channel.message_encoding,
                              "messages": counts.get(cid, 0)}
    return out
