"""MAVLink speed figures: lock-step throughput, real-time loop jitter, setpoint latency.

Run: ``python benchmarks/bench_mavlink.py [--ticks N] [--realtime-seconds S] [--latency-trials K]``

1. Lock-step: the simulated ArduSub and the driver on one SimClock over UDP
   loopback, a 20 Hz mission-like loop (tick, update, send a setpoint):
   ticks per second and the speed-up over real time.
2. Real time: ``diverid sim`` in its own process, the driver in this one
   running a 20 Hz control loop on the real clock; how late each iteration
   wakes relative to its schedule (p50 / p99 / max), target p99 < 5 ms.
3. Setpoint-to-thruster latency over loopback: the driver changes the
   setpoint; the simulator (real time, 100 Hz loop, in a thread of this
   process so both read the same monotonic clock) records when the
   MANUAL_CONTROL arrived and when its control loop first drove the
   thrusters with it.
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import statistics
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from drivers.clock import RealClock  # noqa: E402
from drivers.mavlink import MavlinkVehicle  # noqa: E402
from drivers.sim.autopilot import SimulatedAutopilot  # noqa: E402
from drivers.sim.lockstep import Lockstep  # noqa: E402
from drivers.vehicle import Setpoint  # noqa: E402

CONTROL_HZ = 20.0


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, math.ceil(q / 100 * len(ordered)) - 1))
    return ordered[index]


def bench_lockstep(ticks: int) -> None:
    dt = 1.0 / CONTROL_HZ
    with Lockstep.on_loopback(dt=dt) as ls:
        v = ls.vehicle
        v.connect()
        v.arm()
        v.set_mode("ALT_HOLD")
        start = time.perf_counter()
        for i in range(ticks):
            ls.tick()
            v.update()
            v.send_setpoint(Setpoint(surge=0.6, sway=0.2 * math.sin(i / 20), yaw=0.3 * math.cos(i / 30)))
        elapsed = time.perf_counter() - start
        sent, received = v.packets_sent, v.packets_received
    rate = ticks / elapsed
    print(f"lock-step sim+driver ({CONTROL_HZ:g} Hz loop, dt {dt * 1000:g} ms): {rate:,.0f} ticks/s, "
          f"{rate * dt:,.0f}x real time ({ticks} ticks in {elapsed:.2f} s; "
          f"{sent / ticks:.1f} packets up, {received / ticks:.1f} down per tick)")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_realtime_jitter(seconds: float) -> None:
    clock = RealClock()
    port = free_udp_port()
    with MavlinkVehicle(f"udpin:127.0.0.1:{port}", clock=clock) as v:
        sim = subprocess.Popen([sys.executable, "-m", "mission", "sim", "--mavlink", f"udpout:127.0.0.1:{port}",
                                "--duration", str(seconds + 15)], stdout=subprocess.DEVNULL)
        try:
            v.connect(timeout=15)
            v.arm()
            v.set_mode("STABILIZE")
            period = 1.0 / CONTROL_HZ
            lateness, work = [], []
            next_tick = clock.now() + period
            for i in range(int(seconds * CONTROL_HZ)):
                clock.sleep_until(next_tick)
                woke = clock.now()
                lateness.append(woke - next_tick)
                v.update()
                v.send_setpoint(Setpoint(surge=0.5, yaw=0.2 * math.sin(i / 10)))
                work.append(clock.now() - woke)
                next_tick += period
        finally:
            sim.terminate()
            sim.wait(timeout=10)
    ms = [x * 1000 for x in lateness]
    print(f"real-time {CONTROL_HZ:g} Hz control loop over {seconds:g} s ({len(ms)} iterations), wake-up "
          f"jitter: p50 {percentile(ms, 50):.3f} ms, p99 {percentile(ms, 99):.3f} ms, max {max(ms):.3f} ms "
          f"(target p99 < 5 ms: {'met' if percentile(ms, 99) < 5 else 'NOT met'}); "
          f"loop work p99 {percentile([w * 1000 for w in work], 99):.3f} ms")


def bench_latency(trials: int) -> None:
    clock = RealClock()
    with MavlinkVehicle("udpin:127.0.0.1:0", clock=clock) as v:
        ap = SimulatedAutopilot(f"udpout:127.0.0.1:{v.local_port}", clock=clock, rate_hz=100)
        runner = threading.Thread(target=ap.run_realtime, daemon=True)
        runner.start()
        try:
            v.connect(timeout=10)
            v.arm()  # MANUAL: the thruster demand is the pilot input itself
            received, driven = [], []
            period = 1.0 / CONTROL_HZ
            next_tick = clock.now() + period
            i = 0
            while len(received) < trials:  # a mission-like 20 Hz loop; the setpoint flips every 4th tick
                clock.sleep_until(next_tick)
                next_tick += period
                v.update()
                target = 0.5 if (i // 4) % 2 == 0 else -0.5
                flipped = i % 4 == 0
                i += 1
                sent_at = clock.now()
                v.send_setpoint(Setpoint(surge=target))
                if not flipped or v.last_control_sent_at < sent_at:
                    continue
                deadline = sent_at + 0.5
                while not (ap.last_pilot_input_at is not None and ap.last_pilot_input_at >= sent_at
                           and ap.last_step_at is not None and ap.last_step_at >= ap.last_pilot_input_at
                           and ap.thrust_demand.surge * target > 0):
                    if clock.now() > deadline:
                        raise RuntimeError("setpoint never reached the simulated thrusters")
                    time.sleep(0.0002)
                received.append(ap.last_pilot_input_at - sent_at)
                driven.append(ap.last_step_at - sent_at)
        finally:
            ap.stop()
            runner.join(timeout=5)
            ap.close()
    rx = [x * 1000 for x in received]
    out = [x * 1000 for x in driven]
    print(f"setpoint-to-thruster latency over loopback ({trials} changes, simulator loop 100 Hz): "
          f"MANUAL_CONTROL received after median {statistics.median(rx):.3f} ms (p99 {percentile(rx, 99):.3f} ms); "
          f"thrusters driven after median {statistics.median(out):.3f} ms (p99 {percentile(out, 99):.3f} ms)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=4000, help="lock-step ticks (default 4000)")
    parser.add_argument("--realtime-seconds", type=float, default=15.0, help="real-time loop length (default 15)")
    parser.add_argument("--latency-trials", type=int, default=100, help="setpoint changes timed (default 100)")
    args = parser.parse_args()
    bench_lockstep(args.ticks)
    bench_realtime_jitter(args.realtime_seconds)
    bench_latency(args.latency_trials)


if __name__ == "__main__":
    main()
