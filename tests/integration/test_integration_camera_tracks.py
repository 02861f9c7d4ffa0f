"""Two real people in a replayed video, through the mission's camera port
(``perception.backend: mediapipe``): every person is tracked, the DRP
follows one track number while both are in view, and when that diver leaves
the DRP goes stale and then follows the other one under *another* number —
the switch DATA_COLLECTION watches for — and the queued poses never mix the
two people.

The video is built here from bus.jpg's two front men (the cream-coated one
nearer: larger, so the DRP follows him); skipped without the photo or the
pose models.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import photos  # tests/data (pytest pythonpath)

from drivers.clock import SimClock
from mission.spec import load_mission_text

from test_integration_camera import SCRIPTED, _mission_text

pytestmark = pytest.mark.slow

FPS = 30.0


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    path = photos.photo_for_mediapipe("bus.jpg")
    bus = cv2.imread(str(path))

    def person(name, height):
        x0, y0, x1, y1 = (int(v) for v in photos.BUS_PEOPLE[name])
        crop = bus[y0 - 20:y1 + 20, max(0, x0 - 10):x1 + 10]
        return cv2.resize(crop, None, fx=height / crop.shape[0], fy=height / crop.shape[0],
                          interpolation=cv2.INTER_AREA)

    near, far = person("cream_coat", 600), person("black_coat", 420)
    out = tmp_path_factory.mktemp("tracks") / "two.avi"
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (1280, 720))
    for i in range(90):  # 3 s
        canvas = np.full((720, 1280, 3), (120, 110, 100), np.uint8)
        fx = 850 - i
        canvas[200:200 + far.shape[0], fx:fx + far.shape[1]] = far
        if i < 30:  # the near man walks out of view after 1 s
            nx = 250 + 2 * i
            canvas[60:60 + near.shape[0], nx:nx + near.shape[1]] = near
        writer.write(canvas)
    writer.release()
    return out


def test_the_drp_follows_one_track_and_a_switch_is_another_number(video):
    from mission.integration.camera import build_mediapipe_perception

    spec = load_mission_text(_mission_text(str(video)), base_dir=SCRIPTED.parent)
    clock = SimClock(100.0)
    port = build_mediapipe_perception(spec, clock, {})
    followed, everyone, queued_tracks = [], [], set()
    try:
        for k in range(1, 61):  # 20 Hz ticks over the 3 s video
            now = 100.0 + 0.05 * k
            clock.sleep_until(now)
            port.update(now)
            drp = port.drp(now)
            followed.append(None if drp is None else drp.track)
            everyone.append(sorted(t.track for t in port.tracks(now)))
            queued_tracks.add(port.tracked.track)
    finally:
        port.close()
    first = [t for t in followed[:18] if t is not None]
    assert len(first) >= 15 and len(set(first)) == 1, followed
    # Both men tracked (two numbers) while both are in view.
    assert sum(len(tracks) == 2 for tracks in everyone[:18]) >= 15, everyone
    # The near man left at 1 s: the DRP keeps his number until it goes stale
    # (perception.drp_stale_after, 1 s), then follows the other man by his own.
    assert set(t for t in followed[:38] if t is not None) == {first[0]}, followed
    later = [t for t in followed[42:] if t is not None]
    assert len(later) >= 15 and set(later) == {later[-1]} and later[-1] != first[0], followed
    assert all(len(tracks) == 1 for tracks in everyone[42:]), everyone
    # The poses queued for identification switched with the track (never a mix).
    assert {first[0], later[-1]} <= {str(t) for t in queued_tracks if t is not None}
