"""Pose backend figures: frames per second per person count, and detection under a colour cast.

1. Frames per second of the mediapipe backend in video (tracking) mode at
   720p with 1, 2 and 4 people walking across the frame (the two front men of
   bus.jpg, pasted), and 1080p with one: median and best fps over
   interleaved rounds, CPU milliseconds per frame (all threads), people found
   per frame and how often the person detector ran. Target: the camera's
   30 fps at 720p for one person. One core (one thread, detector inline)
   and two cores (the default: landmarks of several people on two threads,
   detector in the background) side by side.
2. People found on the real photos (bus.jpg: 4 people, zidane.jpg: 2) and on
   water-cast copies, at 0.5x / 1x / 1.5x.
3. Detection rate with colour correction off / auto / on / variants on
   images with a synthetic blue-green cast of varying strength: the share
   of person crops where all 10 identification keypoints are found.

Needs the pose extra, mediapipe's model files, the built person detector
(python -m perception.pose.build_models) and the photos
(tests/data/fetch_photos.sh). Run:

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


def people_frames(photo, boxes, size, people, count=16):
    """``count`` frames of ``size`` with ``people`` persons (the photo's people
    in turn) walking across a plain background."""
    width, height = size
    crops = []
    for box in boxes:
        x0, y0, x1, y1 = (int(v) for v in box)
        crops.append(photo[max(0, y0 - 20):y1 + 20, max(0, x0 - 10):x1 + 10])
    target = (0.8 if people == 1 else 0.6) * height
    frames = []
    slot = width / people
    for i in range(count):
        canvas = np.full((height, width, 3), (120, 100, 60), np.uint8)
        for k in range(people):
            person = crops[k % len(crops)]
            scale = target / person.shape[0]
            person = cv2.resize(person, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            ph, pw = person.shape[:2]
            x = int(k * slot + (slot - pw) / 2) + (i * width // 300) * (1 if k % 2 == 0 else -1)
            x = min(max(0, x), width - pw)
            y = (height - ph) // 2 + (k % 2) * height // 20
            canvas[y:y + ph, x:x + pw] = person
        frames.append(canvas)
    return frames


def frames_per_second(backend, frames, n, start_index=0):
    """Wall-clock frames per second over ``n`` frames, CPU milliseconds per
    frame (all threads of this process) and the mean number of people found."""
    found = 0
    start, cpu_start = time.perf_counter(), time.process_time()
    for i in range(start_index, start_index + n):
        image = frames[i % len(frames)]
        found += len(backend.detect(Frame(i / 30, image.shape[1], image.shape[0], image, index=i)))
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return n / elapsed, 1000 * cpu / n, found / n


def bench_fps(photo, boxes, n, rounds):
    """Setups are timed in interleaved rounds (the machine is shared: load
    drifts); the median and the best round are printed, and the CPU time per
    frame, which other processes do not inflate. One core (landmarks on one
    thread, the detector inline) and two cores (the default: landmarks of
    several people on two threads, the detector in the background) side by
    side."""
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    setups = (("1 core", {"num_threads": 1, "pipelined": False}), ("2 cores", {}))
    per_round = max(1, n // rounds)
    print(f"== mediapipe backend, video (tracking) mode, {rounds} rounds x {per_round} frames; "
          "1 core: landmarks on one thread, detector inline; 2 cores (default): landmarks on two threads, "
          "detector in the background ==")
    head = "".join(f"{f'{name} {what}':>{w}}" for what, w in (("fps", 13), ("best", 13), ("CPU ms", 15))
                   for name, _ in setups)
    print(f"{'frame':>6} {'people':>6} {head} {'found':>6} {'detector runs':>14}")
    cases = [("720p", (1280, 720), 1), ("720p", (1280, 720), 2), ("720p", (1280, 720), 4),
             ("1080p", (1920, 1080), 1)]
    for label, size, people in cases:
        frames = people_frames(photo, list(boxes.values()), size, people)
        backends = [MediaPipePoseBackend(**options) for _, options in setups]
        for backend in backends:
            frames_per_second(backend, frames, 5)  # start the tracks
        results = [[] for _ in setups]
        runs_before = [b.detector_runs for b in backends]
        for r in range(rounds):
            for k, backend in enumerate(backends):
                results[k].append(frames_per_second(backend, frames, per_round, 5 + r * per_round))
        columns = {"fps": [], "best": [], "cpu": [], "found": [], "runs": []}
        for backend, res, before in zip(backends, results, runs_before):
            columns["runs"].append(backend.detector_runs - before)
            backend.close()
            fps, cpu, found = (np.array(col) for col in zip(*res))
            columns["fps"].append(np.median(fps))
            columns["best"].append(fps.max())
            columns["cpu"].append(np.median(cpu))
            columns["found"].append(found.mean())
        row = "".join(f"{v:13.1f}" for v in columns["fps"]) + "".join(f"{v:13.1f}" for v in columns["best"]) + \
            "".join(f"{v:15.1f}" for v in columns["cpu"])
        print(f"{label:>6} {people:>6} {row} {min(columns['found']):6.2f} "
              f"{'/'.join(str(r) for r in columns['runs']):>8} of {rounds * per_round}")
    print("target: 30 fps (camera rate) at 720p for one person; CPU ms: CPU time per frame, all threads")


def bench_people_found(photos):
    from perception.pose.color import underwater_cast
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    backend = MediaPipePoseBackend(static_image_mode=True)
    print("\n== people found on the real photos (static mode, colour correction auto) ==")
    print(f"{'photo':<12} {'people':>6} {'variant':<10} {'0.5x':>5} {'1x':>5} {'1.5x':>5}  {'ms/image at 1x':>14}")
    for name, people in photos.PEOPLE_COUNT.items():
        image = cv2.imread(str(photos.cached_photo(name)))
        for variant in ("original", "cast"):
            counts, ms = [], 0.0
            for factor in (0.5, 1.0, 1.5):
                scaled = cv2.resize(image, None, fx=factor, fy=factor)
                if variant == "cast":
                    scaled = underwater_cast(scaled)
                start = time.perf_counter()
                counts.append(len(backend.detect(Frame(0.0, scaled.shape[1], scaled.shape[0], scaled))))
                if factor == 1.0:
                    ms = 1000 * (time.perf_counter() - start)
            print(f"{name:<12} {people:>6} {variant:<10} {counts[0]:>5} {counts[1]:>5} {counts[2]:>5}  {ms:14.0f}")
    backend.close()


def cast_variants(count, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield dict(red=float(rng.uniform(0.05, 0.35)), green=float(rng.uniform(0.45, 0.8)),
                   blue=float(rng.uniform(0.8, 1.0)), haze=float(rng.uniform(0.1, 0.4)))


def bench_detection_rate(photo, boxes, count):
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    corrections = {"off": "off", "auto (default)": "auto", "on": "on",
                   "on, + CLAHE": ColorCorrection(mode="on", clahe=True),
                   "on, stretch": ColorCorrection(mode="on", method="stretch")}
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
    from perception.pose.build_models import PERSON_DETECTOR, built_model

    if importlib.util.find_spec("mediapipe") is None or built_model(PERSON_DETECTOR) is None:
        print("mediapipe or the person detector is missing; see docs/pose.md for the install and "
              "build steps", file=sys.stderr)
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
    if all(photos.cached_photo(name) is not None for name in photos.PEOPLE_COUNT):
        bench_people_found(photos)
    if args.casts > 0:
        bench_detection_rate(photo, photos.BUS_PEOPLE, args.casts)
    return 0


if __name__ == "__main__":
    sys.exit(main())
