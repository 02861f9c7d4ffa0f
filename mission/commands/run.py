"""``diverid run FILE``: run a mission (exit 0: target identified, 1: not, 2: bad input)."""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import time
from pathlib import Path

NAME = "run"
HELP = ("Run a mission file. Exit code 0 when the target was identified, 1 when it ends "
        "without (including a failsafe abort), 2 for invalid input, 130 on Ctrl-C or SIGTERM "
        "before the target was identified. Every abort commands neutral and, unless "
        "vehicle.disarm_on_abort is false, disarms.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="the mission YAML file")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override a value, e.g. parameters.F=20 or "
                             "parameters.target=diver_C (repeatable)")
    parser.add_argument("--log", metavar="FILE",
                        help="mission log (JSON Lines); default runs/<mission>-<time>.jsonl")
    parser.add_argument("--resume", metavar="LOG",
                        help="continue the interrupted mission of this log (same mission file): "
                             "its saved samples and on-line models are reused, nothing already "
                             "collected is collected again; it restarts in INIT (arm, mode) and "
                             "searches for the divers again")
    parser.add_argument("--quiet", action="store_true", help="no status line and no summary")
    parser.add_argument("--annotate", metavar="OUT.mp4|DIR",
                        help="write the camera frames with skeletons, filter verdicts, DRP, "
                             "mission state and identity to a video (.mp4/.avi/...) or a folder "
                             "of PNGs (image backends only: mediapipe, onnx)")
    from ..live import add_arguments as add_live_arguments
    add_live_arguments(parser)  # --mcap, --foxglove, --operator, --web


def _sigterm_as_interrupt(signum, frame):
    raise KeyboardInterrupt


class FrameSinks:
    """Annotated camera frames to the live outputs (recording, web page) and to
    ``--annotate``'s writer; closing it closes only that writer (the live
    outputs close after the mission's last record)."""

    def __init__(self, live):
        self.live = live
        self.writer = None

    def write(self, image, index=None) -> None:
        self.live.write(image, index)
        if self.writer is not None:
            self.writer.write(image, index)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def run(args: argparse.Namespace) -> int:
    from ..collected import SampleStore, load_resume, restore, resumed_models
    from ..engine import Engine, check_parts
    from ..live import LiveOutputs
    from ..log import MissionLog, format_summary
    from ..spec import load_mission
    from ..status import ProgressLines, StatusLine
    from ..wiring import build_parts

    from ..preflight import check_vehicle

    spec = load_mission(args.file, args.overrides)
    check_vehicle(spec)  # the driver's own checks (its flight modes), before anything is built
    if args.annotate and spec.perception.backend not in ("mediapipe", "onnx"):
        from perception.errors import InputError
        raise InputError(f"--annotate needs camera frames, but perception.backend is "
                         f"{spec.perception.backend!r} (expected mediapipe or onnx)",
                         spec.where("perception.backend"))
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", spec.name)
    log_path = Path(args.log) if args.log else \
        Path("runs") / f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}.jsonl"
    # --resume: the interrupted mission's log, samples and models are checked before
    # anything is built or written (a bad one is one line and exit 2).
    carried = load_resume(args.resume, spec, log_path) if args.resume else None
    store = SampleStore(log_path)  # where the poses collected and the on-line models go
    parts = build_parts(spec)
    overlay_state: dict = {"state": None, "identity": None, "confidence": None, "identities": {}}
    identities_of = None  # each track's identity, for annotated camera frames
    try:
        models = resumed_models(carried, parts.trainer) if carried is not None else None
        live = LiveOutputs(args, spec, log_path)
    except BaseException:
        parts.close()
        raise
    if hasattr(parts.perception, "annotate_to"):  # camera frames: to the recording (and --annotate)
        from perception.annotate import track_identities as identities_of
        frames = FrameSinks(live)
        if args.annotate:
            from perception.annotate import AnnotatedWriter
            try:
                frames.writer = AnnotatedWriter(args.annotate, fps=spec.perception.camera_rate)
            except BaseException:
                live.close()
                parts.close()
                raise
        parts.perception.annotate_to(frames, lambda: (overlay_state["state"],
                                                      overlay_state["identity"],
                                                      overlay_state["confidence"]),
                                     identities=lambda: overlay_state["identities"])
    status = StatusLine(enabled=False if args.quiet else None)
    progress = None if args.quiet else ProgressLines(status=status)

    def on_tick(ctx) -> None:
        # What the next annotated frame shows: the state now and the latest decision.
        decision = ctx.decisions[-1] if ctx.decisions else None
        overlay_state.update(state=ctx.state,
                             identity=(decision.label or "unknown") if decision else None,
                             confidence=decision.confidence if decision else None,
                             identities=identities_of(ctx.decisions) if identities_of else {})
        status.update(ctx)
        live.on_tick(ctx)

    try:
        check_parts(spec, parts.models, parts.trainer)
        if carried is not None:
            initial = carried.initial_state
            on_start = lambda ctx: restore(ctx, carried, models)  # noqa: E731
        else:
            initial = on_start = None
        engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception,
                        clock=parts.clock, models=parts.models, trainer=parts.trainer,
                        log=MissionLog(log_path), on_tick=on_tick, initial_state=initial,
                        on_start=on_start)
        engine.ctx.store = store
        if progress is not None:  # one line per transition, decision, error... as it happens
            engine.add_listener(progress)
        store.begin(carried)
        live.attach(engine, parts.clock)
        previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
        try:
            result = engine.run()
        finally:
            signal.signal(signal.SIGTERM, previous)
            status.close()
    finally:
        try:
            parts.close()
        finally:
            live.close()
    if not args.quiet:
        _print_summary(engine, log_path, store, live, format_summary)
    if result.success:  # the target was identified, even if Ctrl-C cut the end short
        return 0
    return 130 if result.interrupted else 1


def _print_summary(engine, log_path, store, live, format_summary) -> None:
    """The summary on stdout; a closed pipe (``| head``) cuts it short quietly."""
    try:
        print(format_summary(engine.summary()))
        print(f"log: {log_path}")
        if store.path.exists():
            print(f"samples: {store.path} ({store.rows} poses)")
        if store.models_saved is not None:
            print(f"on-line models: {store.models_saved}")
        print(f"recording: {live.mcap_path}")
        sys.stdout.flush()
    except BrokenPipeError:
        # Nobody reads stdout any more: point it at /dev/null so that the
        # interpreter's last flush does not complain, and keep the exit code.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
