"""The live mission page in a real headless browser (Chromium and chromedriver from
Debian, driven by Selenium): it loads, updates while a mission runs, and its
buttons skip a diver, pause, retarget, resume and abort it.

The mission is ``diverid run`` in its own process on the real clock (the
scripted online mission: a minute and a half to the end, so the page has
something to follow) with ``--web 127.0.0.1:0``. CI installs the browser
(.ci/run); on a machine without it these tests skip, and under CI they fail.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from mission.log import read_log

REPO = Path(__file__).resolve().parents[2]
ONLINE = REPO / "mission" / "missions" / "online_scripted.yaml"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")

pytestmark = pytest.mark.slow


@pytest.fixture
def browser():
    if CHROMIUM is None or CHROMEDRIVER is None:
        if os.environ.get("CI"):
            pytest.fail("CI must have chromium and chromium-driver (.ci/run installs them)")
        pytest.skip("no headless browser here (apt-get install chromium chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1400,1200"):
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


def start_mission(tmp_path, *extra: str):
    log = tmp_path / "web.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mission.cli", "run", str(ONLINE), "--quiet", "--log", str(log),
         "--set", "parameters.clock=real", "--web", "127.0.0.1:0", *extra],
        cwd=REPO, env=dict(os.environ, PYTHONUNBUFFERED="1"), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    assert "live mission page is at http://" in line, line
    return proc, line.split(" at ")[1].strip(), log


def wait_until(condition, timeout=20.0, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_the_page_follows_the_mission_and_its_buttons_command_it(browser, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    proc, url, log = start_mission(tmp_path)
    try:
        browser.get(url)
        wait_until(lambda: browser.find_element(By.TAG_NAME, "body").get_attribute("data-ready"),
                   what="the first update")
        text = lambda element_id: browser.find_element(By.ID, element_id).text  # noqa: E731
        assert text("mission") == "diverid — online-three-divers"
        # It updates while the mission runs: mission time goes on, the state moves on,
        # the diagram lights the active state, the distance chart fills.
        first = float(text("elapsed"))
        wait_until(lambda: float(text("elapsed")) >= first + 2.0, what="mission time on the page")
        wait_until(lambda: text("state") == "APPROACH", what="APPROACH on the page")
        active = browser.find_elements(By.CSS_SELECTOR, "#diagram .node.active title")
        assert [a.get_attribute("textContent") for a in active] == ["APPROACH"]
        assert browser.execute_script("return window.diverid.series.distance.length") >= 5
        assert "INIT -> SEARCH (ready)" in text("log")

        browser.find_element(By.ID, "skip").click()  # not this diver: on to the next one
        wait_until(lambda: "skip: ACCEPTED" in text("reply"), what="the skip reply")
        wait_until(lambda: "APPROACH -> SEARCH (lost)" in text("log"), what="APPROACH left by lost")

        browser.find_element(By.ID, "pause").click()
        wait_until(lambda: text("paused") == "PAUSED", what="PAUSED on the page")
        assert "pause: ACCEPTED" in text("reply")
        held_state, held_at = text("state"), float(text("elapsed"))
        time.sleep(3.0)
        assert text("state") == held_state and text("paused") == "PAUSED"
        assert float(text("elapsed")) >= held_at + 2.0  # mission time goes on while held

        Select(browser.find_element(By.ID, "target-choice")).select_by_visible_text("diver_B")
        browser.find_element(By.ID, "set-target").click()
        wait_until(lambda: "target: ACCEPTED (target diver_B)" in text("reply"), what="the target reply")
        browser.find_element(By.ID, "resume").click()
        wait_until(lambda: text("paused") == "", what="the pause lifted")

        # The page's API refuses what is not a command, in one clear answer.
        request = urllib.request.Request(url + "api/command", data=b'{"command": "explode"}',
                                         headers={"Content-Type": "application/json"})
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(request, timeout=10)
        assert refused.value.code == 400
        assert "pause, resume, abort, target, skip" in json.loads(refused.value.read())["message"]

        browser.find_element(By.ID, "abort").click()
        wait_until(lambda: "ended: aborted" in text("outcome"), what="the end on the page")
        assert proc.wait(timeout=30) == 1
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=20)
    records = read_log(log)
    web = [(r["command"], r["result"]) for r in records if r["event"] == "operator"]
    assert web == [("skip", "ACCEPTED"), ("pause", "ACCEPTED"), ("target", "ACCEPTED"),
                   ("resume", "ACCEPTED"), ("abort", "ACCEPTED")]
    assert any(r["event"] == "note" and "skipped by the operator (web 127.0.0.1)" in r["message"]
               for r in records)
    assert {r["sender"] for r in records if r["event"] == "operator"} == {"web 127.0.0.1"}
    pause = next(r for r in records if r["event"] == "pause")
    resume = next(r for r in records if r["event"] == "resume")
    assert pause["state"] == resume["state"] == held_state and resume["paused"] >= 2.5
    assert records[-1]["event"] == "summary" and records[-1]["safe_stop"]["disarm"] in (
        "disarmed", "already disarmed")


def test_a_busy_address_is_one_clear_line(tmp_path):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = subprocess.run(
            [sys.executable, "-m", "mission.cli", "run", str(ONLINE), "--quiet",
             "--log", str(tmp_path / "x.jsonl"), "--web", f"127.0.0.1:{port}"],
            cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "--web" in proc.stderr and str(port) in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.mcap").exists()  # refused before its start: nothing recorded


def test_camera_frames_and_the_diagram_without_graphviz(tmp_path, monkeypatch):
    """The page's camera view serves the latest annotated frame; without Graphviz the
    diagram is the mission's Mermaid text."""
    import cv2
    import numpy as np

    import mission.web as web
    from mission.engine import Engine
    from mission.graph import to_mermaid
    from mission.operator import OperatorDesk
    from mission.spec import load_mission
    from mission.wiring import build_parts

    spec = load_mission(ONLINE)
    parts = build_parts(spec)
    engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception, clock=parts.clock,
                    models=parts.models, trainer=parts.trainer)
    monkeypatch.setattr(web.shutil, "which", lambda name: None)
    page = web.MissionPage(spec, OperatorDesk(engine), "127.0.0.1", 0)
    page.start()
    try:
        with pytest.raises(urllib.error.HTTPError) as none_yet:
            urllib.request.urlopen(page.url + "camera.jpg", timeout=10)
        assert none_yet.value.code == 404
        frame = np.zeros((120, 160, 3), np.uint8)
        cv2.circle(frame, (80, 60), 30, (0, 255, 0), 3)
        page.write(frame, 0)
        with urllib.request.urlopen(page.url + "camera.jpg", timeout=10) as reply:
            assert reply.headers["Content-Type"] == "image/jpeg"
            served = cv2.imdecode(np.frombuffer(reply.read(), np.uint8), cv2.IMREAD_COLOR)
        assert served.shape == frame.shape and np.abs(served.astype(int) - frame).mean() < 5
        with urllib.request.urlopen(page.url + "api/status", timeout=10) as reply:
            assert json.loads(reply.read())["frames"] == 1
        with urllib.request.urlopen(page.url + "diagram", timeout=10) as reply:
            assert reply.headers["Content-Type"].startswith("text/plain")
            assert reply.read().decode() == to_mermaid(spec)
    finally:
        page.close()
        parts.close()


def test_the_simulator_page_shows_the_vehicle_a_ground_station_flies(browser, tmp_path):
    """``diverid sim --web``: armed and ALT_HOLD by the MAVLink driver, driven forward;
    the page follows."""
    import socket

    from selenium.webdriver.common.by import By

    from drivers.clock import RealClock
    from drivers.mavlink import MavlinkVehicle
    from drivers.vehicle import Setpoint

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sim = subprocess.Popen([sys.executable, "-m", "mission.cli", "sim", "--mavlink",
                            f"udpout:127.0.0.1:{port}", "--duration", "120", "--web", "127.0.0.1:0"],
                           cwd=REPO, env=dict(os.environ, PYTHONUNBUFFERED="1"),
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    vehicle = None
    try:
        sim.stdout.readline()  # what it simulates
        line = sim.stdout.readline()
        assert "live vehicle page is at http://" in line, line
        browser.get(line.split(" at ")[1].strip())
        wait_until(lambda: browser.find_element(By.TAG_NAME, "body").get_attribute("data-ready"),
                   what="the first update")
        text = lambda element_id: browser.find_element(By.ID, element_id).text  # noqa: E731
        assert text("armed") == "disarmed" and text("gcs") == "not heard"
        vehicle = MavlinkVehicle(f"udpin:127.0.0.1:{port}", clock=RealClock())
        vehicle.connect(timeout=20)
        vehicle.arm(timeout=10)
        vehicle.set_mode("ALT_HOLD", timeout=10)
        wait_until(lambda: text("armed") == "ARMED" and text("mode") == "ALT_HOLD",
                   what="ARMED ALT_HOLD on the page")
        assert text("gcs").startswith("heard")
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and browser.execute_script(
                "return window.sim.status.north") < 1.0:
            vehicle.send_setpoint(Setpoint(surge=0.6))
            vehicle.update()
            time.sleep(0.05)
        assert browser.execute_script("return window.sim.status.north") >= 1.0
        assert browser.execute_script("return window.sim.track.length") >= 5
        assert "armed" in text("events") and "ALT_HOLD" in text("events")
    finally:
        if vehicle is not None:
            vehicle.close()
        sim.terminate()
        sim.wait(timeout=20)
