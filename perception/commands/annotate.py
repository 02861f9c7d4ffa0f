"""``diverid annotate``: what the robot saw and decided, drawn on the frames.

Runs a pose backend over a video, image folder or camera and writes a video
(``.mp4``/``.avi`` …) or a folder of PNG frames showing each person's
skeleton and box, the pose filter's verdict (kept, or rejected with the
first rule that failed) and the DRP estimate (distance, bearing,
elevation). Camera intrinsics for the DRP come from a horizontal field of
view (``--hfov``; default: the robot camera preset's underwater FOV).
"""

from __future__ import annotations

import argparse

from .extract import add_source_arguments, make_backend_from_args, open_source_from_args, progress

NAME = "annotate"
HELP = "Write a video or PNG frames with skeletons, pose-filter verdicts and the DRP estimate."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_source_arguments(parser)
    parser.add_argument("--out", required=True, metavar="VIDEO|DIR",
                        help="a video file (.mp4, .avi, .mov, .mkv) or a folder for PNG frames")
    parser.add_argument("--hfov", type=float, metavar="DEG",
                        help="camera horizontal field of view in degrees, for the DRP estimate "
                             "(default: the 1080p robot camera preset's underwater FOV)")
    parser.add_argument("--no-drp", action="store_true", help="do not estimate or draw the DRP")


def run(args) -> int:
    from perception.annotate import AnnotatedWriter, FrameAnnotator, filter_verdicts
    from perception.camera import CAMERA_PRESETS
    from perception.errors import InputError
    from perception.filtering import PoseFilter
    from perception.tracking import PersonTracker

    hfov = args.hfov if args.hfov is not None else CAMERA_PRESETS["1080p"].horizontal_fov_deg
    if not 1.0 <= hfov < 180.0:
        raise InputError(f"is {hfov!r} (expected a field of view in degrees, 1 to 179)", "--hfov")
    source = open_source_from_args(args)
    backend = writer = None
    pose_filter = PoseFilter()
    annotator = FrameAnnotator(pose_filter=pose_filter, horizontal_fov_deg=None if args.no_drp else hfov)
    frames_with_person = persons = kept = 0
    tracker = PersonTracker()
    try:
        backend = make_backend_from_args(args, source)
        writer = AnnotatedWriter(args.out, fps=source.fps)
        for frame in progress(source, args):
            detections = tracker.update(backend.detect(frame), frame.timestamp)
            verdicts = filter_verdicts(detections, pose_filter)
            with_pose = [v for v in verdicts if v is not None]
            persons += len(with_pose)
            frames_with_person += bool(with_pose)
            kept += sum(v.kept for v in with_pose)
            writer.write(annotator.annotate(frame, detections, verdicts=verdicts), frame.index)
    finally:
        source.close()
        if backend is not None:
            backend.close()
        if writer is not None:
            writer.close()
    if source.stats.read == 0:
        raise InputError(f"no frame could be read ({source.stats.skipped} broken/unreadable; expected a "
                         "video or images OpenCV can decode)", str(source.name))
    print(f"frames read:      {source.stats.read} ({source.stats.skipped} broken/unreadable skipped)")
    print(f"persons found:    {persons} in {frames_with_person} frames ({len(tracker.tracks)} tracks)")
    print(f"poses kept:       {kept} of {persons} by the pose filter")
    print(f"annotated frames: {writer.written} to {writer.path}")
    return 0
