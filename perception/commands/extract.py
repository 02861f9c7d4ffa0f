"""``diverid extract``: recordings → keypoint dataset rows.

Runs a pose backend over a video, a folder of images or a camera, tracks
every person found (:class:`perception.tracking.PersonTracker`: a stable
track number per person), judges the poses with the paper's pose filter and
appends the kept ones to a keypoint dataset CSV (:mod:`perception.datasets`)
with an extra ``track`` column. ``--subject NAME`` labels the largest person
of each frame (one row per frame); ``--subject 1=diver_a,2=diver_b`` labels
those tracks, one row per mapped person per frame, so footage of several
divers at once builds a dataset of several people. The file's header is
checked before anything is processed, so one file can collect many
recordings safely; rows are appended in chunks, so an interrupted run keeps
what it had done.

Frame sources come from :mod:`perception.sources` (the mission runtime reads
the same ones through :mod:`drivers.camera`).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

NAME = "extract"
HELP = "Run a pose backend over a video or image folder and append the poses to a keypoint dataset CSV."

#: Rows are appended to the CSV every this many kept poses.
WRITE_CHUNK = 200


def positive_number(text: str) -> float:
    """argparse type: a finite number above 0 (a frame rate); '0', 'nan', 'inf' are refused."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"found {text!r}, expected a finite number above 0")
    return value


def add_source_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``extract`` and ``annotate``: input, backend, colour."""
    parser.add_argument("--input", required=True, metavar="VIDEO_OR_FOLDER",
                        help="a video file, a folder of images, or camera:N for a camera device")
    parser.add_argument("--backend", default="mediapipe", metavar="NAME",
                        help="pose backend: mediapipe (default) or onnx")
    parser.add_argument("--model", metavar="FILE.onnx", help="the ONNX pose model (onnx backend)")
    parser.add_argument("--box", metavar="X0,Y0,X1,Y1",
                        help="fixed person box in pixels for every frame (onnx backend; default: "
                             "MediaPipe's person detector)")
    parser.add_argument("--color-correction", choices=("auto", "on", "off"), default="auto",
                        help="white-balance frames: auto (default: only frames with a colour cast, as "
                             "under water), on (every frame) or off")
    parser.add_argument("--no-color-correction", action="store_true", help="the same as --color-correction off")
    parser.add_argument("--clahe", action="store_true",
                        help="also equalise contrast (CLAHE) after the white balance")
    parser.add_argument("--fps", type=positive_number, default=30.0,
                        help="frame rate for image-folder timestamps and PNG-to-video output (default 30)")
    parser.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_source_arguments(parser)
    parser.add_argument("--subject", required=True, metavar="NAME|TRACK=NAME,...",
                        help="the label of the largest person of each frame, or track numbers mapped to "
                             "labels (1=diver_a,2=diver_b: one row per mapped person per frame)")
    parser.add_argument("--role", required=True, choices=("diver", "swimmer"), help="diver or swimmer")
    parser.add_argument("--session", required=True, help="recording session label (camera, day, distance …)")
    parser.add_argument("--out", required=True, metavar="FILE.csv",
                        help="keypoint dataset CSV; created, or appended to when it exists")
    parser.add_argument("--annotate", metavar="OUT.mp4|DIR",
                        help="also write annotated frames: a video file or a folder of PNGs")
    parser.add_argument("--keep-rejected", action="store_true",
                        help="write poses the pose filter rejects too (default: kept poses only)")


def parse_box(text: str | None):
    """``"x0,y0,x1,y1"`` → a tuple of floats (or None)."""
    from perception.errors import InputError

    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4 or not (values[2] > values[0] and values[3] > values[1]):
        raise InputError(f"is {text!r} (expected X0,Y0,X1,Y1 in pixels with X1 > X0 and Y1 > Y0)", "--box")
    return values


def open_source_from_args(args):
    """The frame source ``--input`` names (InputError when it cannot be read)."""
    from perception.sources import ImageFolderSource, VideoFileSource, open_source, parse_device
    from perception.errors import InputError

    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"is {args.max_frames} (expected at least 1)", "--max-frames")
    underwater = not args.no_color_correction and args.color_correction != "off"
    device = parse_device(args.input)
    if device is not None:
        return open_source({"type": "camera", "device": device, "underwater": underwater,
                            "max_frames": args.max_frames})
    path = Path(args.input)
    if path.is_dir():
        return ImageFolderSource(path, fps=args.fps, underwater=underwater, max_frames=args.max_frames)
    return VideoFileSource(path, underwater=underwater, max_frames=args.max_frames)


def make_backend_from_args(args, source):
    """The pose backend ``--backend`` names, set up for ``source``."""
    from perception.sources import ImageFolderSource
    from perception.errors import InputError
    from perception.pose.color import ColorCorrection
    from perception.pose.registry import backend_takes_images, make_backend

    name = args.backend
    if not backend_takes_images(name):
        raise InputError(f"the {name!r} backend reads simulated frames, not pixels (expected mediapipe or onnx)",
                         "--backend")
    mode = "off" if args.no_color_correction or not source.underwater else args.color_correction
    color = False if mode == "off" else ColorCorrection(mode=mode, clahe=args.clahe)
    options = {}
    if name == "mediapipe":
        # Unrelated images get the detector every time; video is tracked.
        options["static_image_mode"] = isinstance(source, ImageFolderSource)
    elif name == "onnx":
        if not args.model:
            raise InputError("the onnx backend needs --model FILE.onnx", "--model")
        options["model"] = args.model
        box = parse_box(args.box)
        if box is not None:
            options["box"] = box
    if args.model and name != "onnx":
        raise InputError(f"--model is for the onnx backend (got --backend {name})", "--model")
    if args.box and name != "onnx":
        raise InputError(f"--box is for the onnx backend (got --backend {name})", "--box")
    return make_backend(name, color_correction=color, **options)


def progress(source, args):
    """A tqdm bar over the source's frames (hidden when stderr is not a terminal)."""
    from tqdm import tqdm

    total = len(source) if hasattr(source, "__len__") and len(source) else None
    if total is not None and args.max_frames is not None:
        total = min(total, args.max_frames)
    return tqdm(source, total=total, unit="frame", desc=Path(str(source.name)).name,
                disable=True if args.no_progress else None, file=sys.stderr)


def check_appendable(path: Path) -> None:
    """Before hours of processing, not after: an existing non-empty ``path``
    must start with the keypoint dataset header (appends go there)."""
    import csv

    from perception.datasets import HEADER
    from perception.errors import InputError

    if path.is_dir():
        raise InputError("is a folder (expected a CSV file name)", str(path))
    if not path.exists() or path.stat().st_size == 0:
        return
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            header = tuple(h.strip() for h in next(csv.reader(fh), []))
    except UnicodeDecodeError:
        header = ()
    if header[:len(HEADER)] != HEADER:
        raise InputError("cannot append: the file's header is not the keypoint dataset format (expected it "
                         f"to start with {','.join(HEADER[:8])},...; choose a new --out file)", str(path))
    if header[len(HEADER):] != ("track",):
        raise InputError(f"cannot append: the file's extra columns are {list(header[len(HEADER):])} (expected "
                         "['track'], the column extract writes; choose a new --out file)", str(path))


def parse_subjects(text: str) -> str | dict[int, str]:
    """``--subject``: a label, or ``"1=diver_a,2=diver_b"`` → {1: "diver_a", 2: "diver_b"}."""
    from perception.errors import InputError

    text = str(text).strip()
    if not text:
        raise InputError("is empty (expected a label)", "--subject")
    if "=" not in text:
        return text
    mapping: dict[int, str] = {}
    for item in text.split(","):
        number, _, name = item.partition("=")
        try:
            track = int(number.strip())
        except ValueError:
            track = 0
        if track < 1 or not name.strip() or track in mapping:
            raise InputError(f"has {item.strip()!r} (expected TRACK=NAME with a track number from 1, each "
                             "track once, e.g. 1=diver_a,2=diver_b)", "--subject")
        mapping[track] = name.strip()
    return mapping


def largest(detections) -> int | None:
    """Index of the detection with the largest box among those with keypoints (or None)."""
    with_pose = [i for i, d in enumerate(detections) if d.keypoints is not None]
    if not with_pose:
        return None
    return max(with_pose, key=lambda i: (detections[i].box[2] - detections[i].box[0])
               * (detections[i].box[3] - detections[i].box[1]))


@dataclass
class ExtractSummary:
    """Counts of one extraction."""

    frames_read: int = 0
    frames_skipped: int = 0
    skipped_items: list[str] = field(default_factory=list)
    frames_with_person: int = 0
    persons_found: int = 0
    poses_judged: int = 0
    poses_kept: int = 0
    rows_written: int = 0
    rejections: dict[str, int] = field(default_factory=dict)

    def lines(self) -> list[str]:
        skipped = f"{self.frames_skipped} broken/unreadable skipped"
        if self.skipped_items:
            shown = ", ".join(self.skipped_items[:5]) + (" …" if len(self.skipped_items) > 5 else "")
            skipped += f" ({shown})"
        out = [f"frames read:      {self.frames_read} ({skipped})",
               f"persons found:    {self.persons_found} in {self.frames_with_person} frames",
               f"poses kept:       {self.poses_kept} of {self.poses_judged} by the pose filter"]
        if self.rejections:
            top = sorted(self.rejections.items(), key=lambda kv: -kv[1])
            out.append("  first failed rule: " + ", ".join(f"{rule} {n}" for rule, n in top))
        return out


def run(args) -> int:
    import numpy as np

    from perception.annotate import AnnotatedWriter, FrameAnnotator, filter_verdicts
    from perception.datasets import KeypointDataset, write_keypoint_csv
    from perception.errors import InputError
    from perception.filtering import PoseFilter
    from perception.tracking import PersonTracker

    if not str(args.session).strip():
        raise InputError("is empty (expected a label)", "--session")
    subjects = parse_subjects(args.subject)
    out = Path(args.out)
    check_appendable(out)
    source = open_source_from_args(args)
    backend = None
    writer = None
    summary = ExtractSummary()
    pending: list[tuple[int, int, int, np.ndarray, str, int]] = []
    pose_filter = PoseFilter()
    tracker = PersonTracker()

    def flush() -> None:
        if not pending:
            return
        n = len(pending)
        data = KeypointDataset(np.stack([p[3] for p in pending]), np.array([p[4] for p in pending]),
                               np.full(n, args.role), np.full(n, args.session.strip()),
                               np.array([p[0] for p in pending]), np.array([float(p[1]) for p in pending]),
                               np.array([float(p[2]) for p in pending]), source=str(out),
                               extra={"track": np.array([p[5] for p in pending])})
        write_keypoint_csv(out, data, append=True)
        summary.rows_written += n
        pending.clear()

    try:
        backend = make_backend_from_args(args, source)
        annotator = None
        if args.annotate:
            writer = AnnotatedWriter(args.annotate, fps=source.fps)
            from perception.camera import CAMERA_PRESETS

            # The DRP needs intrinsics: the robot camera preset's field of view.
            annotator = FrameAnnotator(pose_filter=pose_filter,
                                       horizontal_fov_deg=CAMERA_PRESETS["1080p"].horizontal_fov_deg)
        for frame in progress(source, args):
            detections = tracker.update(backend.detect(frame), frame.timestamp)
            summary.persons_found += sum(d.keypoints is not None for d in detections)
            verdicts = filter_verdicts(detections, pose_filter)
            if isinstance(subjects, str):
                chosen = largest(detections)
                rows = [] if chosen is None else [(chosen, subjects)]
            else:
                rows = [(i, subjects[d.track]) for i, d in enumerate(detections)
                        if d.keypoints is not None and d.track in subjects]
            summary.frames_with_person += bool(rows)
            for i, name in rows:
                subject, verdict = detections[i], verdicts[i]
                summary.poses_judged += 1
                if verdict.kept:
                    summary.poses_kept += 1
                else:
                    summary.rejections[verdict.failed_rule] = summary.rejections.get(verdict.failed_rule, 0) + 1
                if verdict.kept or args.keep_rejected:
                    pending.append((frame.index, frame.width, frame.height, subject.keypoints, name,
                                    subject.track))
                    if len(pending) >= WRITE_CHUNK:
                        flush()
            if writer is not None:
                writer.write(annotator.annotate(frame, detections, verdicts=verdicts), frame.index)
    finally:
        flush()
        summary.frames_read = source.stats.read
        summary.frames_skipped = source.stats.skipped
        summary.skipped_items = list(source.stats.skipped_items)
        source.close()
        if backend is not None:
            backend.close()
        if writer is not None:
            writer.close()
    if summary.frames_read == 0:
        raise InputError(f"no frame could be read ({summary.frames_skipped} broken/unreadable; expected a "
                         "video or images OpenCV can decode)", str(source.name))
    for line in summary.lines():
        print(line)
    who = subjects if isinstance(subjects, str) else ", ".join(f"track {k} = {v}" for k, v in subjects.items())
    print(f"wrote {summary.rows_written} rows to {out} (subject {who}, role {args.role}, "
          f"session {args.session.strip()})")
    if writer is not None:
        print(f"annotated frames: {writer.written} to {writer.path}")
    return 0
