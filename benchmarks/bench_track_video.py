"""Track numbers on a video made from a real photo: are they stable?

The photo (bus.jpg: 4 people, two of them cut by the photo's side edges;
zidane.jpg: 2) is scaled to the frame's height, placed on a 1280-wide 720p
frame and panned 3 px a frame to the right for 30 frames, then back, as the
tests do. Each frame goes through the mediapipe backend in video mode and the
PersonTracker. Printed per setup (original / water cast): people found per
frame (min, mean), the distinct track numbers, the track numbers of each
person (by position in the photo) and how often the person detector ran.

Needs the pose extra, mediapipe's model files, the built person detector and
the photos (tests/data/fetch_photos.sh). Run:

    python benchmarks/bench_track_video.py [--photo bus.jpg] [--frames 60] [--verbose]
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
sys.path.insert(0, str(ROOT / "tests" / "data"))

from perception.pose.base import Frame  # noqa: E402
from perception.pose.color import underwater_cast  # noqa: E402
from perception.tracking import PersonTracker  # noqa: E402

import photos  # noqa: E402  (tests/data/photos.py)


def run(name: str, cast: bool, frames: int, verbose: bool, step: float, **backend_options) -> dict:
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    image = cv2.imread(str(photos.cached_photo(name)))
    if cast:
        image = underwater_cast(image)
    backend = MediaPipePoseBackend(**backend_options)
    tracker = PersonTracker()
    found, numbers_of = [], {}
    start = time.perf_counter()
    try:
        for i, (scale, shift, frame) in enumerate(photos.panned_video(image, frames, step=step)):
            people = tracker.update(backend.detect(Frame(i / 30, frame.shape[1], frame.shape[0], frame,
                                                         index=i)), i / 30)
            found.append(len(people))
            for det in people:
                numbers_of.setdefault(photos.person_at(name, det.box, scale, shift), set()).add(det.track)
            if verbose:
                print(f"frame {i:3d} shift {shift:4.0f}: " + "  ".join(
                    f"#{d.track} {photos.person_at(name, d.box, scale, shift)} ({d.box[0]:.0f}-{d.box[2]:.0f})" for d in people))
    finally:
        backend.close()
    return {"found": np.array(found), "numbers": numbers_of, "tracks": len(tracker.tracks),
            "runs": backend.detector_runs, "seconds": time.perf_counter() - start}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photo", default="bus.jpg", choices=sorted(photos.PEOPLE_COUNT))
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--step", type=float, default=-1.0, help="pan, pixels a frame (default -1)")
    parser.add_argument("--verbose", action="store_true", help="print every frame's tracks")
    parser.add_argument("--pipelined", action="store_true", help="detector in the background (default: inline)")
    args = parser.parse_args(argv)
    from perception.pose.build_models import PERSON_DETECTOR, built_model

    if importlib.util.find_spec("mediapipe") is None or built_model(PERSON_DETECTOR) is None:
        print("mediapipe or the person detector is missing; see docs/pose.md", file=sys.stderr)
        return 1
    if photos.cached_photo(args.photo) is None:
        print("the photo is missing: run tests/data/fetch_photos.sh", file=sys.stderr)
        return 1
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"{args.photo}: {photos.PEOPLE_COUNT[args.photo]} people, {args.frames} frames panned; "
          f"load average {load}")
    print(f"{'variant':<9} {'found min/mean':>15} {'tracks':>7} {'detector runs':>14} {'s':>6}  track numbers per person")
    for cast in (False, True):
        r = run(args.photo, cast, args.frames, args.verbose, args.step, pipelined=args.pipelined)
        per_person = ", ".join(f"{p}: {sorted(n)}" for p, n in sorted(r["numbers"].items()))
        print(f"{'cast' if cast else 'original':<9} {r['found'].min():>7d} / {r['found'].mean():<5.2f} "
              f"{r['tracks']:>7d} {r['runs']:>14d} {r['seconds']:>6.1f}  {per_person}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
