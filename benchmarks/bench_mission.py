"""Whole-mission speed: a three-diver offline mission in lock-step over real MAVLink.

Run: ``python benchmarks/bench_mission.py [--repeat N] [--target LABEL] [--preset NAME ...]
[--set KEY=VALUE ...]``

Each preset of ``--preset`` (default: ``calm`` and ``pool``, the latter with
its stranger, occlusion, bubbles, turbidity, latency and frame drops) is
measured in turn, with the same target.

The shipped ``mission/missions/offline.yaml`` (the simulated ArduSub in this
process, the MAVLink driver talking to it over UDP on 127.0.0.1, lock-step
with the simulated clock; the simulated divers, camera, pose backend, DRP
estimator, pose filter and the pre-trained models), by default with a target
that is not in the water, so the robot checks all three divers: the longest
mission. Printed per run and as the median of ``--repeat`` runs:

- simulated mission time, wall time and CPU time of the mission itself
  (``Engine.run``), and the speed-up over real time (target ≥ 50×);
- where the time goes: lock-step simulation (autopilot + MAVLink both ways),
  perception (camera frames, pose backend, DRP estimator), the rest (engine,
  states, control, log) — and the cost per engine tick and per camera frame;
- the set-up (mission file, models, simulator sockets), which is paid once.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from mission.engine import Engine  # noqa: E402
from mission.log import MissionLog  # noqa: E402
from mission.spec import load_mission  # noqa: E402
from mission.trials import default_mission  # noqa: E402
from mission.wiring import build_parts  # noqa: E402

TARGET_SPEEDUP = 50.0


class Timed:
    """Wraps a callable and sums the wall time spent in it."""

    def __init__(self, fn):
        self.fn = fn
        self.seconds = 0.0
        self.calls = 0

    def __call__(self, *args):
        start = time.perf_counter()
        try:
            return self.fn(*args)
        finally:
            self.seconds += time.perf_counter() - start
            self.calls += 1


def run_once(overrides: list[str]) -> dict:
    start = time.perf_counter()
    spec = load_mission(default_mission("offline"), overrides)
    parts = build_parts(spec)
    setup = time.perf_counter() - start
    try:
        vehicle_update = Timed(parts.vehicle.update)
        perception_update = Timed(parts.perception.update)
        parts.vehicle.update = vehicle_update
        parts.perception.update = perception_update
        engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception, clock=parts.clock,
                        models=parts.models, trainer=parts.trainer, log=MissionLog())
        wall0, cpu0 = time.perf_counter(), time.process_time()
        result = engine.run()
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        frames = parts.perception.frames
        mavlink = parts.vehicle.driver.packets_sent + parts.vehicle.autopilot.packets_sent
    finally:
        parts.close()
    return {"outcome": result.outcome, "states": len(engine.state_sequence()),
            "checked": len(engine.ctx.decisions), "sim": result.time, "wall": wall, "cpu": cpu,
            "setup": setup, "ticks": vehicle_update.calls, "frames": frames,
            "vehicle": vehicle_update.seconds, "perception": perception_update.seconds,
            "packets": mavlink}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs (default 3)")
    parser.add_argument("--target", default="diver_4",
                        help="target label (default diver_4: not in the water, all divers checked)")
    parser.add_argument("--preset", dest="presets", action="append", default=None,
                        metavar="NAME", help="simulator.preset to measure (repeatable; default "
                                             "calm and pool)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a mission value (repeatable)")
    args = parser.parse_args()
    for preset in args.presets or ["calm", "pool"]:
        measure(args, [f"simulator.preset={preset}", f"parameters.target={args.target}",
                       *args.overrides])
    return 0


def measure(args, overrides: list[str]) -> None:
    print(f"mission: {default_mission('offline')} {' '.join('--set ' + o for o in overrides)}")
    runs = []
    for i in range(args.repeat):
        r = run_once(overrides)
        runs.append(r)
        rest = r["wall"] - r["vehicle"] - r["perception"]
        print(f"run {i + 1}: {r['outcome']}, {r['checked']} divers checked, {r['states']} states; "
              f"{r['sim']:.1f} s simulated in {r['wall']:.2f} s wall / {r['cpu']:.2f} s CPU "
              f"= {r['sim'] / r['wall']:.1f}x real time (CPU {r['sim'] / r['cpu']:.1f}x); "
              f"set-up {r['setup']:.2f} s")
        print(f"       {r['ticks']} ticks, {r['frames']} camera frames, {r['packets']} MAVLink "
              f"packets; lock-step {r['vehicle']:.2f} s ({1e3 * r['vehicle'] / r['ticks']:.2f} "
              f"ms/tick), perception {r['perception']:.2f} s "
              f"({1e3 * r['perception'] / max(r['frames'], 1):.2f} ms/frame), rest {rest:.2f} s")
    speedup = statistics.median(r["sim"] / r["wall"] for r in runs)
    cpu_speedup = statistics.median(r["sim"] / r["cpu"] for r in runs)
    verdict = "meets" if speedup >= TARGET_SPEEDUP else "below"
    print(f"median speed-up over real time: {speedup:.1f}x wall, {cpu_speedup:.1f}x CPU "
          f"({verdict} the {TARGET_SPEEDUP:g}x target); median CPU per mission "
          f"{statistics.median(r['cpu'] for r in runs):.2f} s")


if __name__ == "__main__":
    sys.exit(main())
