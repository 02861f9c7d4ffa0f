"""The camera perception port on a vehicle that never sends LOCAL_POSITION_NED (issue 11).

A simulated ArduSub, just booted and with no EKF origin ever (a sub without
GPS or DVL), talks MAVLink over 127.0.0.1 to the driver; the camera port gets
the vehicle as a real mission wires it (``TelemetryPose`` in ``shared``) and
must still give a DRP that stays fixed in the world while the vehicle turns,
saying once that it works from attitude and depth alone.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

import pose_fakes  # tests/perception (pytest pythonpath)
from drivers.sim.autopilot import AutopilotParams
from drivers.sim.dynamics import VehicleState, wrap_angle
from drivers.sim.lockstep import Lockstep
from drivers.vehicle import Setpoint
from mission.integration.camera import ATTITUDE_ONLY_NOTICE, CameraPerception, VehicleAttitude, _vehicle_yaw
from mission.integration.sim import TelemetryPose
from perception.filtering import PoseFilter

DT = 0.05


class CentredDiver:
    """A pose backend that finds one upright diver centred in every frame."""

    def detect(self, frame):
        from perception.pose.base import PersonDetection

        kps = pose_fakes.pose(scale=2.0)
        kps[:, :2] += np.array([frame.width / 2, frame.height / 2]) - kps[[5, 6, 11, 12], :2].mean(axis=0)
        xy = kps[:, :2]
        return [PersonDetection((*np.nanmin(xy, axis=0), *np.nanmax(xy, axis=0)), 0.9, kps, frame.timestamp,
                                (frame.width, frame.height))]

    def close(self):
        pass


class HalfSecondClip:
    """A 10 fps 1080p recording, half a second long."""

    underwater = True

    def __init__(self):
        from drivers.camera import SourceStats

        self.stats = SourceStats()

    def __iter__(self):
        from perception.pose.base import Frame

        for index in range(5):
            self.stats.read += 1
            yield Frame(index / 10.0, 1920, 1080, np.zeros((4, 4, 3), np.uint8), index=index)

    def close(self):
        pass


def test_the_camera_port_works_from_attitude_alone_and_says_so_once(caplog):
    options = {"boot": True, "params": AutopilotParams(boot_origin_s=None),  # never an EKF origin
               "initial_state": VehicleState(z=2.0, yaw=0.5)}
    with Lockstep.on_loopback(dt=DT, autopilot_options=options) as ls:
        vehicle = ls.vehicle
        vehicle.connect()
        vehicle.set_mode("STABILIZE")
        heading = _vehicle_yaw({"vehicle_pose": TelemetryPose(lambda: vehicle.telemetry, 2.0)})
        assert isinstance(heading, VehicleAttitude)
        port = CameraPerception(HalfSecondClip(), CentredDiver(), PoseFilter(), ls.clock, rate_hz=10.0,
                                stale_after_s=30.0, horizontal_fov_deg=75.0, live=False,
                                start_time=ls.clock.now(), vehicle_yaw=heading)
        caplog.set_level(logging.WARNING, logger="mission.integration.camera")
        for _ in range(round(1.0 / DT)):  # the clip plays while the vehicle sits still
            ls.tick()
            vehicle.update()
            port.update(ls.clock.now())
        t = vehicle.telemetry
        assert t.position is None and math.isfinite(t.yaw) and math.isfinite(t.depth)
        drp = port.drp(ls.clock.now())
        assert drp is not None and drp.bearing == pytest.approx(0.0, abs=0.02)  # centred in the image
        seen_at, yaw_then = port.estimator.latest(ls.clock.now()).world_bearing, t.yaw
        assert seen_at == pytest.approx(yaw_then, abs=0.02)  # the heading was used, without a position

        vehicle.arm(timeout=5.0)  # the booting vehicle refuses for 2 s, then arms
        for _ in range(round(2.0 / DT)):  # turn right
            ls.tick()
            vehicle.update()
            vehicle.send_setpoint(Setpoint(yaw=0.5))
            port.update(ls.clock.now())
        turned = wrap_angle(vehicle.telemetry.yaw - yaw_then)
        assert turned > 0.3
        drp = port.drp(ls.clock.now())
        assert drp is not None and drp.bearing == pytest.approx(-turned, abs=0.05)  # the diver stayed put

        assert port.take_notices() == [ATTITUDE_ONLY_NOTICE]
        assert port.take_notices() == []  # once
        warnings = [r for r in caplog.records if r.name == "mission.integration.camera"]
        assert [r.getMessage() for r in warnings] == [ATTITUDE_ONLY_NOTICE]
        assert vehicle.telemetry.position is None  # still no local position all along


def test_with_a_local_position_nothing_is_said():
    with Lockstep.on_loopback(dt=DT, autopilot_options={"initial_state": VehicleState(z=2.0)}) as ls:
        ls.vehicle.connect()
        heading = VehicleAttitude(lambda: ls.vehicle.telemetry)
        ls.run(0.5, each_tick=ls.vehicle.update)
        assert ls.vehicle.telemetry.position is not None
        assert heading() == pytest.approx(ls.autopilot.state.yaw, abs=0.01)
        assert heading.take_notices() == [] and not heading.attitude_only


def test_the_perception_ports_notice_reaches_the_mission_log(run_mission):
    """A port's one-off notice (e.g. the attitude-only DRP above) is a 'perception' log record."""
    said = []

    def hook(engine):
        said.append(ATTITUDE_ONLY_NOTICE)
        engine.ctx.perception.take_notices = lambda: [said.pop()] if said else []

    run = run_mission("offline", "parameters.target=diver_A", engine_hook=hook)
    records = run.log.of("perception")
    assert [r["message"] for r in records] == [ATTITUDE_ONLY_NOTICE]
    assert records[0]["state"] is not None
