"""Annotated video plays in a real browser: headless Chromium (Debian's, driven
by Selenium) decodes the H.264 .mp4 that ``AnnotatedWriter`` writes, frame
size and duration as written — and refuses the MPEG-4 part 2 (``mp4v``) file
OpenCV writes, which is what the annotated output used to be. CI installs
the browser (.ci/run); without it these tests skip, and under CI they fail."""

from __future__ import annotations

import os
import shutil
import time

import cv2
import numpy as np
import pytest

from perception.annotate import AnnotatedWriter, FrameAnnotator
from perception.pose.base import Frame, PersonDetection

from pose_fakes import pose

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None or CHROMEDRIVER is None:
        if os.environ.get("CI"):
            pytest.fail("CI must have chromium and chromium-driver (.ci/run installs them)")
        pytest.skip("no headless browser here (apt-get install chromium chromium-driver)")
    pytest.importorskip("av")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


def play(browser, folder, name, timeout=20.0):
    """Load ``name`` in a <video> element; its state once decodable or failed."""
    page = folder / "page.html"
    page.write_text(f'<video id="v" src="{name}" muted preload="auto"></video>')
    browser.get(page.as_uri())
    deadline = time.monotonic() + timeout
    while True:
        state = browser.execute_script(
            'const v = document.getElementById("v");'
            'return {ready: v.readyState, error: v.error ? v.error.code : null,'
            '        width: v.videoWidth, height: v.videoHeight, duration: v.duration};')
        if state["ready"] >= 2 or state["error"] is not None or time.monotonic() > deadline:
            return state


def annotated_frames(n=30, size=(640, 360)):
    annotator = FrameAnnotator()
    for i in range(n):
        image = np.full((size[1], size[0], 3), 60, np.uint8)
        kps = pose(shift=(3 * i, 0))
        det = PersonDetection((40.0 + 3 * i, 20.0, 200.0 + 3 * i, 340.0), 0.9, kps, i / 30, size)
        det.track = 1
        yield annotator.annotate(Frame(i / 30, size[0], size[1], image, index=i), [det], identities={1: "diver_a"})


def test_the_annotated_mp4_plays_in_chromium(browser, tmp_path):
    with AnnotatedWriter(tmp_path / "seen.mp4", fps=30) as writer:
        for frame in annotated_frames():
            writer.write(frame)
    state = play(browser, tmp_path, "seen.mp4")
    assert state["error"] is None and state["ready"] >= 2, state
    assert (state["width"], state["height"]) == (640, 360)
    assert state["duration"] == pytest.approx(1.0, abs=0.1)


def test_the_old_mp4v_output_does_not_play(browser, tmp_path):
    writer = cv2.VideoWriter(str(tmp_path / "old.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30, (640, 360))
    for frame in annotated_frames(10):
        writer.write(frame)
    writer.release()
    state = play(browser, tmp_path, "old.mp4")
    assert state["error"] == 4, state  # MEDIA_ERR_SRC_NOT_SUPPORTED
