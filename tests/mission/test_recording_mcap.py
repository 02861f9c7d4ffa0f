"""Every run writes an MCAP file that the ``mcap`` reader (a tool we did not write) opens.

The shipped simulator mission is run as ``diverid run`` runs it; the file is
then read back with ``mcap`` and ``mcap-protobuf-support``: each channel
with Foxglove's well-known schema (or our JSON schema), and what it carries
matches the JSON Lines log of the same run. A camera mission (a real photo
through BlazePose) adds annotated JPEG frames; ``--foxglove`` serves the same
channels live over Foxglove's WebSocket protocol.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from mission.cli import main
from mission.log import read_log

pytest.importorskip("foxglove")
pytest.importorskip("mcap")

REPO = Path(__file__).resolve().parents[2]
OFFLINE_SIM = REPO / "mission" / "missions" / "offline.yaml"

FOXGLOVE_CHANNELS = {"/tf": "foxglove.FrameTransform", "/scene": "foxglove.SceneUpdate",
                     "/log": "foxglove.Log"}
JSON_CHANNELS = {"/mission/state": "diverid.MissionState", "/mission/identity": "diverid.Identity",
                 "/mission/drp": "diverid.DRP", "/mission/records": "diverid.LogRecord"}


def decoded(path: Path) -> dict[str, list]:
    """topic → decoded messages, read with the mcap reader and its protobuf decoder."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding == "json":
                out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, proto in reader.iter_decoded_messages(
                topics=[*FOXGLOVE_CHANNELS, "/camera/annotated"]):
            out.setdefault(channel.topic, []).append((message.log_time, proto))
    return out


@pytest.fixture(scope="module")
def simulated_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("recording")
    log = out / "offline.jsonl"
    assert main(["run", str(OFFLINE_SIM), "--log", str(log), "--quiet"]) == 0
    return log, log.with_suffix(".mcap")


def test_the_shipped_mission_is_recorded_with_foxglove_schemas(simulated_run):
    from mission.recording import read_channels

    log, mcap = simulated_run
    assert mcap.is_file()
    channels = read_channels(mcap)
    for topic, schema in FOXGLOVE_CHANNELS.items():
        assert channels[topic]["schema"] == schema and channels[topic]["schema_encoding"] == "protobuf"
        assert channels[topic]["messages"] > 0
    for topic, schema in JSON_CHANNELS.items():
        assert channels[topic]["schema"] == schema
        assert channels[topic]["message_encoding"] == "json" and channels[topic]["messages"] > 0
    assert "/camera/annotated" not in channels  # the simulator's camera gives poses, not images


def test_recording_carries_what_the_log_says(simulated_run):
    log, mcap = simulated_run
    records = read_log(log)
    topics = decoded(mcap)
    # Every JSON Lines record, unchanged and at its mission time.
    assert [r for _, r in topics["/mission/records"]] == records
    assert [t for t, _ in topics["/mission/records"]] == [round(r["t"] * 1e9) for r in records]
    # The state channel follows the transitions; identity the decisions.
    states = [m["state"] for _, m in topics["/mission/state"] if m["event"] in ("start", "transition")]
    summary = records[-1]
    assert summary["event"] == "summary" and states == summary["states"]
    assert [(m["diver"], m["label"]) for _, m in topics["/mission/identity"]] == \
        [(d["diver"], d["label"]) for d in summary["decisions"]]
    # Log lines: one per record, the transitions readable.
    lines = [m.message for _, m in topics["/log"]]
    assert len(lines) == len(records) and "SEARCH -> APPROACH (found)" in lines
    # The vehicle's pose: ned -> vehicle, where the log's samples put it (NED, metres).
    vehicle = [(t, m) for t, m in topics["/tf"] if m.child_frame_id == "vehicle"]
    assert vehicle and all(m.parent_frame_id == "ned" for _, m in vehicle)
    samples = {round(r["t"] * 1e9): r for r in records if r["event"] == "sample" and r["position"]}
    matched = 0
    for t, m in vehicle:
        sample = samples.get(t)
        if sample is None:
            continue
        matched += 1
        north, east, down = sample["position"]
        assert (m.translation.x, m.translation.y, m.translation.z) == pytest.approx(
            (north, east, down), abs=1e-3)
        yaw = 2 * math.atan2(m.rotation.z, m.rotation.w)  # roll/pitch stay small
        assert math.remainder(yaw - sample["heading"], math.tau) == pytest.approx(0, abs=0.05)
    assert matched >= 10
    # The scene: the vehicle, the tracked diver and the simulator's true divers.
    ids = {e.id for _, m in topics["/scene"] for e in m.entities}
    truth = next(r for r in records if r["event"] == "world")["divers"]
    assert {"vehicle", "tracked_diver"} | {f"truth_{i}" for i in range(len(truth))} <= ids


def test_a_simulated_recording_is_a_function_of_the_seed(simulated_run, tmp_path):
    log, mcap = simulated_run
    again = tmp_path / "again.jsonl"
    assert main(["run", str(OFFLINE_SIM), "--log", str(again), "--quiet",
                 "--mcap", str(tmp_path / "named.mcap")]) == 0
    assert not again.with_suffix(".mcap").exists()
    first, second = decoded(mcap), decoded(tmp_path / "named.mcap")
    for topic in JSON_CHANNELS:
        assert first[topic] == second[topic], topic


def test_an_mcap_that_cannot_be_created_is_one_clear_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = main(["run", str(OFFLINE_SIM), "--log", str(tmp_path / "l.jsonl"), "--quiet",
                 "--mcap", str(blocker / "sub" / "x.mcap")])
    err = capsys.readouterr().err
    assert code == 2 and "x.mcap" in err and "Traceback" not in err


def test_camera_frames_with_skeletons_are_recorded(tmp_path):
    """The scripted offline mission on a real video through BlazePose."""
    pytest.importorskip("mediapipe")
    import photos  # tests/data (pytest pythonpath)

    path = photos.cached_photo("bus.jpg")
    if path is None:
        pytest.skip("tests/data/.cache/bus.jpg missing: run tests/data/fetch_photos.sh")
    image = cv2.imread(str(path))
    x0, y0, x1, y1 = (int(v) for v in photos.BUS_PEOPLE["cream_coat"])
    crop = np.ascontiguousarray(image[max(0, y0 - 40):y1 + 40, max(0, x0 - 40):x1 + 40])
    crop = crop[:crop.shape[0] // 2 * 2, :crop.shape[1] // 2 * 2]
    video = tmp_path / "diver.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30.0,
                             (crop.shape[1], crop.shape[0]))
    for _ in range(45):
        writer.write(crop)
    writer.release()
    text = (REPO / "mission" / "missions" / "offline_scripted.yaml").read_text()
    for old, new in (("backend: scripted", "backend: mediapipe"), ("camera: sim", f"camera: {video}"),
                     ("models_dir: ../../models", f"models_dir: {REPO / 'models'}"),
                     ("target: diver_B", "target: diver_1")):
        text = text.replace(old, new)
    mission = tmp_path / "camera.yaml"
    mission.write_text(text)
    for sub in (REPO / "mission" / "missions").glob("*.yaml"):  # its shared sub-missions
        (tmp_path / sub.name).write_text(sub.read_text())
    log = tmp_path / "camera.jsonl"
    assert main(["run", str(mission), "--log", str(log), "--quiet"]) == 1  # the video ends: not found
    frames = decoded(log.with_suffix(".mcap"))["/camera/annotated"]
    assert len(frames) >= 15
    first = frames[0][1]
    assert first.format == "jpeg" and first.frame_id == "camera"
    picture = cv2.imdecode(np.frombuffer(first.data, np.uint8), cv2.IMREAD_COLOR)
    assert picture.shape[:2] == crop.shape[:2]
    # The skeleton and the mission overlay are drawn on the frame.
    assert np.abs(picture.astype(int) - crop).mean() > 2


def test_foxglove_server_serves_the_same_channels(tmp_path):
    websocket = pytest.importorskip("websocket")
    from mission.recording import MissionRecorder

    recorder = MissionRecorder(tmp_path / "live.mcap", foxglove=("127.0.0.1", 0))
    try:
        recorder.on_record({"event": "start", "t": 0.0, "initial": "INIT", "target": None})
        ws = websocket.create_connection(f"ws://127.0.0.1:{recorder.port}",
                                         subprotocols=["foxglove.sdk.v1"], timeout=10)
        try:
            info = json.loads(ws.recv())
            advertised = json.loads(ws.recv())
        finally:
            ws.close()
    finally:
        recorder.close()
    assert info["op"] == "serverInfo" and info["name"] == "diverid"
    assert advertised["op"] == "advertise"
    served = {c["topic"]: c["schemaName"] for c in advertised["channels"]}
    assert {**FOXGLOVE_CHANNELS, **JSON_CHANNELS, "/camera/annotated": "foxglove.CompressedImage"} \
        .items() <= served.items()


def test_a_foxglove_port_that_cannot_be_served_is_one_clear_line(tmp_path, capsys):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = main(["run", str(REPO / "mission" / "missions" / "online_scripted.yaml"), "--quiet",
                     "--log", str(tmp_path / "x.jsonl"), "--foxglove", f"127.0.0.1:{port}"])
    err = capsys.readouterr().err
    assert code == 2 and "--foxglove" in err and str(port) in err and "Traceback" not in err
    assert not (tmp_path / "x.mcap").exists()  # nothing recorded, no file (and no broken one)
