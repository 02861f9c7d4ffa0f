"""Pose backend figures: frames per second and detection rate under a colour cast.

1. Frames per second of the mediapipe backend (tracking mode, colour
   correction on, as for underwater video) at 720p and 1080p, on frames of a
   real person moving across the image. Target: the camera's 30 fps; at least
   20 fps at 720p. Also shown: without early downscaling (max_input_side=None)
   and without colour correction, to see what each costs.
2. Detection rate with and without colour correction on images with a
   synthetic blue-green underwater cast of varying strength (red strongly
   attenuated, green less, blue-green haze added): the share of person crops
   where all 10 identification keypoints are found.

Needs mediapipe and the test photo (tests/data/fetch_photos.sh). Run:

    python benchmarks/bench_pose.py [--frames 120] [--rounds 4] [--casts 12]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from perception.keypoints import ID_INDICES  # noqa: E402
from perception.pose.base import Frame  # noqa: E402
from perception.pose.color import ColorCorrection, underwater_cast  # noqa: E402


def load_photos():
    spec = importlib.util.spec_from_file_location("diverid_test_photos", ROOT / "tests" / "data" / "photos.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def moving_person_frames(photo, box, size, count=8):
    """``count`` frames of ``size`` with the person of ``box`` walking across."""
    width, height = size
    x0, y0, x1, y1 = (int(v) for v in box)
    person = photo[max(0, y0 - 20):y1 + 20, max(0, x0 - 20):x1 + 20]
    scale = 0.8 * height / person.shape[0]
    person = cv2.resize(person, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    frames = []
    for i in range(count):
        canvas = np.full((height, width, 3), (120, 100, 60), np.uint8)
        x = width // 3 + i * width // 200
        y = (height - person.shape[0]) // 2
        canvas[y:y + person.shape[0], x:x + person.shape[1]] = person
        frames.append(underwater_cast(canvas, red=0.5, green=0.85, blue=0.95, haze=0.1))
    return frames


def frames_per_second(backend, frames, n, start_index=0):
    """Wall-clock frames per second over ``n`` frames, CPU milliseconds per
    frame (all threads of this process) and the share where a person was found."""
    found = 0
    start, cpu_start = time.perf_counter(), time.process_time()
    for i in range(start_index, start_index + n):
        image = frames[i % len(frames)]
        found += bool(backend.detect(Frame(i / 30, image.shape[1], image.shape[0], image, index=i)))
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return n / elapsed, 1000 * cpu / n, found / n


def bench_fps(photo, boxes, n, rounds):
    """Setups are timed in interleaved rounds (the machine is shared: load
    drifts); the median and the best round are printed, and the CPU time per
    frame, which other processes do not inflate (1000 / it is the rate one
    free core would give)."""
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    setups = (("default (640 px input, colour on)", {}),
              ("no early downscale", {"max_input_side": None}),
              ("no colour correction", {"color_correction": False}))
    per_round = max(1, n // rounds)
    print(f"== mediapipe backend, tracking mode, {rounds} rounds x {per_round} frames ==")
    print(f"{'resolution':>10}  {'setup':<34} {'median fps':>10} {'best fps':>9} {'CPU ms/frame':>13}  {'found':>6}")
    for label, size in (("720p", (1280, 720)), ("1080p", (1920, 1080))):
        frames = moving_person_frames(photo, boxes["black_coat"], size)
        backends = [MediaPipePoseBackend(**options) for _, options in setups]
        for backend in backends:
            frames_per_second(backend, frames, 5)  # warm up the track
        results = [[] for _ in setups]
        for r in range(rounds):
            for k, backend in enumerate(backends):
                results[k].append(frames_per_second(backend, frames, per_round, 5 + r * per_round))
        for (setup, _), backend, res in zip(setups, backends, results):
            backend.close()
            fps, cpu, found = (np.array(col) for col in zip(*res))
            print(f"{label:>10}  {setup:<34} {np.median(fps):10.1f} {fps.max():9.1f} {np.median(cpu):13.1f}"
                  f"  {found.mean():6.0%}")
    print("target: 30 fps (camera rate); at least 20 fps at 720p")


def cast_variants(count, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield dict(red=float(rng.uniform(0.05, 0.35)), green=float(rng.uniform(0.45, 0.8)),
                   blue=float(rng.uniform(0.8, 1.0)), haze=float(rng.uniform(0.1, 0.4)))


def bench_detection_rate(photo, boxes, count):
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    corrections = {"none": False, "gray world (default)": True,
                   "gray world + CLAHE": ColorCorrection(clahe=True),
                   "stretch": ColorCorrection(method="stretch")}
    backends = {name: MediaPipePoseBackend(static_image_mode=True, color_correction=c)
                for name, c in corrections.items()}
    casts = [("original", None)] + [(f"cast {i}", c) for i, c in enumerate(cast_variants(count))]
    complete = {name: [] for name in corrections}
    found = {name: [] for name in corrections}
    for _, params in casts:
        image = photo if params is None else underwater_cast(photo, **params)
        frame = Frame(0.0, image.shape[1], image.shape[0], image)
        for name, backend in backends.items():
            dets = backend.detect_in_boxes(frame, list(boxes.values()))
            complete[name].append(sum(bool(np.isfinite(d.keypoints[ID_INDICES, 0]).all()) for d in dets))
            found[name].append(len(dets))
    for backend in backends.values():
        backend.close()
    people = len(boxes)
    n_cast = len(casts) - 1
    print(f"\n== detection rate on {n_cast} cast versions of the photo x {people} people "
          "(red 0.05-0.35, green 0.45-0.8, haze 0.1-0.4) ==")
    print(f"{'colour correction':<22} {'original':>9} {'person found':>13} {'all 10 keypoints':>17}")
    for name in corrections:
        original = complete[name][0]
        person_rate = sum(found[name][1:]) / (n_cast * people)
        full_rate = sum(complete[name][1:]) / (n_cast * people)
        print(f"{name:<22} {original:>6}/{people} {person_rate:>13.0%} {full_rate:>17.0%}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120, help="frames timed per setup (default 120)")
    parser.add_argument("--rounds", type=int, default=4, help="interleaved timing rounds (default 4)")
    parser.add_argument("--casts", type=int, default=12, help="cast variants for the detection rate (default 12)")
    args = parser.parse_args(argv)
    if importlib.util.find_spec("mediapipe") is None:
        print("mediapipe is not installed; see docs/pose.md for the install step", file=sys.stderr)
        return 1
    photos = load_photos()
    path = photos.cached_photo("bus.jpg")
    if path is None:
        print("the test photo is missing: run tests/data/fetch_photos.sh", file=sys.stderr)
        return 1
    photo = cv2.imread(str(path))
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"cores: {os.cpu_count()}, load average: {load} (other work on the machine lowers the figures)")
    bench_fps(photo, photos.BUS_PEOPLE, args.frames, args.rounds)
    if args.casts > 0:
        bench_detection_rate(photo, photos.BUS_PEOPLE, args.casts)
    return 0


if __name__ == "__main__":
    sys.exit(main())
