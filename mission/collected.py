"""What a mission collects, kept on disk as it arrives, and read back to resume.

Beside the mission log ``runs/NAME.jsonl`` ``diverid run`` writes:

``runs/NAME.samples.csv``
    Every pose DATA_COLLECTION takes, as it arrives (appended and flushed to
    disk batch by batch, so SIGINT, SIGTERM, a crash or a lost link lose
    nothing already taken), in the keypoint dataset format of
    :mod:`perception.datasets` (``diverid train --data`` reads it): ``subject``
    is the robot's name for the diver (``diver_A``... while collecting for
    on-line training, ``#1``... in identification), ``session`` the log's
    name; then the extra columns :data:`EXTRA_COLUMNS`: mission time, phase
    (``training`` / ``identification``), the collection's number, the
    tracker's track, the diver's estimated world bearing and position when
    collected, and the pose's 45 ADRs at full precision (``adr_00``...), so a
    resumed mission uses exactly the features the interrupted one computed.
    Perception ports without poses (the scripted test world makes ADRs
    directly) write rows without keypoints on a 1 x 1 image.
``runs/NAME.models/``
    The on-line models MODEL_TRAINING trained, as a models directory
    (format 2, :meth:`perception.models.ModelSet.save`, every file's SHA-256
    in its manifest); the log's ``models`` record gives the manifest's own
    SHA-256.

The log says what the samples are: a ``collected`` record per completed
collection (its number and diver), a ``checked`` record per diver checked,
and a ``models`` record for saved models. :func:`load_resume` reads these
back for ``diverid run FILE --resume LOG``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from perception.errors import InputError

from .ports import ADR_DIM

SAMPLES_SUFFIX = ".samples.csv"
MODELS_SUFFIX = ".models"
ADR_COLUMNS = tuple(f"adr_{i:02d}" for i in range(ADR_DIM))
EXTRA_COLUMNS = ("t", "phase", "collection", "track", "diver_heading", "diver_north",
                 "diver_east") + ADR_COLUMNS
TRAINING, IDENTIFICATION = "training", "identification"
#: Log records of what was collected (see the module docstring).
COLLECTED_RECORD, CHECKED_RECORD, MODELS_RECORD = "collected", "checked", "models"
#: The new log's record of what a resumed mission carried over (``resume`` is
#: the engine's record of a pause ending).
RESUMED_RECORD = "resumed_from"


def _stem(log_path: Path) -> Path:
    return log_path.with_suffix("") if log_path.suffix == ".jsonl" else log_path


def samples_path(log_path: str | os.PathLike) -> Path:
    """``runs/NAME.samples.csv`` of the log ``runs/NAME.jsonl``."""
    stem = _stem(Path(log_path))
    return stem.with_name(stem.name + SAMPLES_SUFFIX)


def models_path(log_path: str | os.PathLike) -> Path:
    """``runs/NAME.models`` of the log ``runs/NAME.jsonl``."""
    stem = _stem(Path(log_path))
    return stem.with_name(stem.name + MODELS_SUFFIX)


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class SampleStore:
    """Appends the poses a mission collects to its samples file, flushed to
    disk batch by batch (:func:`perception.datasets.write_keypoint_csv`,
    which syncs every append).

    Args:
        log_path: the mission log; the samples go beside it
            (:func:`samples_path`), the models too (:attr:`models_dir`).
    """

    def __init__(self, log_path: str | os.PathLike):
        self.log_path = Path(log_path)
        self.path = samples_path(self.log_path)
        self.models_dir = models_path(self.log_path)
        self.session = _stem(self.log_path).name
        self.rows = 0
        #: The models directory MODEL_TRAINING saved, if it did.
        self.models_saved: Path | None = None
        if (self.path.exists() or self.path.is_symlink()) and not self.path.is_file():
            raise InputError("is not a regular file (expected the place of the mission's "
                             "samples, beside its log)", str(self.path))  # a FIFO would block

    def begin(self, carried: "Carried | None" = None) -> None:
        """Start the samples of the run whose log was just created: the samples
        of an earlier run of the same log go as that log did; a resumed
        mission's file begins with the carried-over samples (whole lines)."""
        if carried is not None and carried.rows:
            with self.path.open("wb") as fh:
                fh.write(carried.lines)
                fh.flush()
                os.fsync(fh.fileno())
            self.rows = carried.rows
        elif self.path.is_file():
            self.path.unlink()

    def write(self, t: float, phase: str, collection: int, diver: str, track: int | None,
              estimate: tuple[float, tuple[float, float] | None], adrs: np.ndarray,
              poses: np.ndarray | None, image_size: tuple[float, float] | None) -> None:
        """Append one batch of ``(k, 45)`` ADRs with their ``(k, 17, 3)`` poses."""
        from perception.datasets import KeypointDataset, write_keypoint_csv
        from perception.keypoints import empty_keypoints

        k = len(adrs)
        if not k:
            return
        if poses is None or len(poses) != k:
            poses, image_size = empty_keypoints(k), None
        width, height = image_size if image_size is not None else (1.0, 1.0)
        heading, position = estimate
        north, east = position if position is not None else (math.nan, math.nan)
        extra = {"t": np.full(k, repr(float(t))), "phase": np.full(k, phase),
                 "collection": np.full(k, str(int(collection))),
                 "track": np.full(k, "" if track is None else str(int(track))),
                 "diver_heading": np.full(k, _number(heading)),
                 "diver_north": np.full(k, _number(north)),
                 "diver_east": np.full(k, _number(east))}
        values = np.asarray(adrs, dtype=np.float64)
        for i, name in enumerate(ADR_COLUMNS):
            extra[name] = np.array([repr(v) for v in values[:, i].tolist()])
        data = KeypointDataset(poses, np.full(k, diver), np.full(k, "diver"),
                               np.full(k, self.session), np.arange(self.rows, self.rows + k),
                               np.full(k, float(width)), np.full(k, float(height)),
                               source=str(self.path), extra=extra)
        write_keypoint_csv(self.path, data, append=True)
        self.rows += k


def _number(value: float) -> str:
    return repr(float(value)) if value is not None and math.isfinite(value) else ""


# --------------------------------------------------------------------------- resuming

@dataclass
class Partial:
    """A collection the interrupted mission had begun and not completed."""

    collection: int
    phase: str
    adrs: np.ndarray
    heading: float
    position: tuple[float, float] | None


@dataclass
class Carried:
    """What ``diverid run --resume LOG`` carries over from an interrupted mission.

    Attributes:
        log: the interrupted mission's log.
        lines, rows: its samples file's complete lines (header included)
            and how many rows they hold; the new samples file starts with them.
        features_by_diver: completed on-line training collections, by the
            robot's name for the diver, in the order they were met.
        collections: ``{diver: collection number}`` of those.
        checked: ``checked`` records of the round the mission was in.
        partial: the last collection, if it was not completed.
        models_dir, models_sha256: saved on-line models (None: none saved).
        target: the target assigned after on-line training.
        next_collection: the first collection number the new mission uses.
        initial_state: where the resumed mission begins (see :func:`load_resume`).
    """

    log: Path
    lines: bytes = b""
    rows: int = 0
    features_by_diver: dict[str, np.ndarray] = field(default_factory=dict)
    collections: dict[str, int] = field(default_factory=dict)
    checked: list[dict] = field(default_factory=list)
    partial: Partial | None = None
    models_dir: Path | None = None
    models_sha256: str | None = None
    model: str | None = None
    target: str | None = None
    next_collection: int = 1
    initial_state: str | None = None


def _read_records(path: Path) -> list[dict]:
    """The records of a mission log, one clear error for anything else; a last
    line cut short (the process was killed mid-write) is left out."""
    where = str(path)
    try:
        if not path.is_file():
            what = "is not a regular file" if path.exists() else "no such mission log"
            raise InputError(f"{what} (expected the .jsonl log of the interrupted mission, "
                             "as `diverid run` printed it)", where)
        data = path.read_bytes()
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot be read ({getattr(exc, 'strerror', None) or exc}; expected a "
                         "mission log)", where) from None
    lines = data.split(b"\n")
    records = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):
            if number == len(lines):  # no newline after it: cut short by a kill
                break
            raise InputError(f"line {number} is not a JSON record (expected a mission log "
                             "written by `diverid run`)", where) from None
        if not isinstance(record, dict) or not isinstance(record.get("event"), str):
            raise InputError(f"line {number} is not a mission log record (expected a JSON "
                             "object with an 'event')", where)
        _check_record(record, number, where)
        records.append(record)
    if not records or records[0]["event"] != "start":
        raise InputError("does not begin with a 'start' record (expected a mission log "
                         "written by `diverid run`)", where)
    return records


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_text(value, limit: int = 4096) -> bool:
    return isinstance(value, str) and 0 < len(value) <= limit and "\x00" not in value


#: What resuming reads of each record: field -> (check, what is expected).
_RECORD_FIELDS = {
    COLLECTED_RECORD: {
        "collection": (lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**31,
                       "a collection number"),
        "diver": (_is_text, "the diver's name"),
        "phase": (lambda v: v in (TRAINING, IDENTIFICATION), f"{TRAINING} or {IDENTIFICATION}"),
        "frames": (lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 < v <= 10**6,
                   "a number of poses")},
    CHECKED_RECORD: {
        "name": (_is_text, "the diver's name"),
        "label": (lambda v: v is None or _is_text(v), "a label or null"),
        "heading": (lambda v: v is None or _is_number(v), "a bearing in radians or null"),
        "position": (lambda v: v is None or (isinstance(v, list) and len(v) == 2
                                              and all(map(_is_number, v))),
                     "[north, east] or null"),
        "unusable": (lambda v: isinstance(v, bool), "true or false"),
        "round": (lambda v: isinstance(v, int) and not isinstance(v, bool), "a round number")},
    MODELS_RECORD: {
        "directory": (lambda v: v is None or _is_text(v), "a directory or null"),
        "manifest_sha256": (lambda v: v is None or (isinstance(v, str) and len(v) == 64),
                            "a SHA-256 or null"),
        "model": (lambda v: v is None or _is_text(v, 100), "a model name")},
    "target": {"target": (lambda v: v is None or _is_text(v, 200), "a diver label")},
    "start": {"mission": (_is_text, "the mission's name"),
              "framework": (lambda v: v in ("offline", "online"), "offline or online")},
}


def _check_record(record: dict, number: int, where: str) -> None:
    for key, (check, expected) in _RECORD_FIELDS.get(record["event"], {}).items():
        value = record.get(key)
        if not check(value):
            shown = repr(value)
            shown = shown if len(shown) <= 60 else shown[:55] + " ..."
            raise InputError(f"line {number}: the {record['event']} record's {key} is {shown} "
                             f"(expected {expected})", where)


def load_resume(log_path: str | os.PathLike, spec, new_log: Path) -> Carried:
    """Read what an interrupted mission left: its log and, beside it, its
    samples and saved models.

    The resumed mission begins in the mission's initial state (INIT: the
    interrupted one ended disarmed, so it arms again and sets the mode, then
    SEARCH finds the divers again) — unless every on-line training
    collection was complete and no models were saved, when it begins in the
    state DATA_COLLECTION's ``all_collected`` leads to (MODEL_TRAINING).
    Divers whose collection was complete stay checked (SEARCH passes them
    by) and are never collected again; the partial collection continues when
    the first diver DATA_COLLECTION meets is the one it was of (same
    estimated position, or heading without positions), else it is left in
    the samples file unused (noted).

    Raises:
        InputError: the log is missing, not a mission log, of another
            mission or framework, already concluded, the new log itself, or
            its samples do not match what it records.
    """
    from .declarations import online_diver_names

    path = Path(log_path)
    where = str(path)
    try:
        same = new_log.resolve() == path.resolve()
    except (OSError, ValueError):
        same = False
    if same:
        raise InputError("is also the new mission's --log (expected a new log: the interrupted "
                         "one is read, never overwritten)", where)
    records = _read_records(path)
    start = records[0]
    if start.get("mission") != spec.name or start.get("framework") != spec.framework:
        raise InputError(f"is the log of {start.get('framework')} mission "
                         f"{start.get('mission')!r}, expected one of {spec.framework} mission "
                         f"{spec.name!r} ({spec.source})", where)
    for record in records:
        if record["event"] == "conclusion" or (record["event"] == "abort"
                                               and record.get("outcome") == "success"):
            raise InputError(f"records a mission that concluded ({record.get('outcome')}: "
                             f"{record.get('reason')}), expected an interrupted one: there is "
                             "nothing to resume", where)
    carried = Carried(path)
    # What the records say: collections completed, divers checked, models saved, target.
    completed: dict[int, dict] = {}
    checks: list[dict] = []
    trained = False
    for record in records:
        event = record["event"]
        if event == COLLECTED_RECORD:
            completed[int(record["collection"])] = record
        elif event == CHECKED_RECORD:
            checks.append(record)
        elif event == MODELS_RECORD:  # training done: the training round's checks are over
            trained, checks, carried.target = True, [], None
            directory = record.get("directory")
            carried.models_dir = Path(directory) if directory else None
            carried.models_sha256 = record.get("manifest_sha256")
            carried.model = record.get("model")
        elif event == "target" and trained:
            carried.target = record.get("target")
    if checks:  # the round the mission was in (a change of target starts another)
        last_round = max(int(c.get("round", 0)) for c in checks)
        carried.checked = [c for c in checks if int(c.get("round", 0)) == last_round]
    samples = samples_path(path)
    if not samples.exists():
        if completed:
            raise InputError(f"records {len(completed)} completed collection(s) but their "
                             f"samples file is missing (expected {samples})", where)
        return _initial(carried, spec, trained)
    data = _read_samples(samples, carried)
    if data is None:
        if completed:
            raise InputError(f"records {len(completed)} completed collection(s) but its samples "
                             f"file {samples} has no rows", where)
        return _initial(carried, spec, trained)
    missing = [c for c in ("collection", "phase", *ADR_COLUMNS) if c not in data.extra]
    if missing:
        raise InputError(f"has no column {missing[0]} (expected the samples file of a mission "
                         "log)", str(samples))
    try:
        numbers = data.extra["collection"].astype(int)
        adrs = np.stack([data.extra[c].astype(np.float64) for c in ADR_COLUMNS], axis=1)
    except (ValueError, OverflowError) as exc:
        raise InputError(f"holds a collection number or ADR that is not a number ({exc})",
                         str(samples)) from None
    if not np.isfinite(adrs).all() or (numbers < 0).any() or (numbers >= 2**31).any():
        raise InputError("holds ADRs that are not finite numbers or collection numbers out of "
                         "range (expected the samples file of a mission log)", str(samples))
    carried.next_collection = int(numbers.max()) + 1
    training_names = online_diver_names(spec.parameters.divers)
    for number, record in sorted(completed.items()):
        rows = numbers == number
        frames = int(record.get("frames", spec.parameters.F))
        if rows.sum() < frames:
            raise InputError(f"records collection {number} of {record.get('diver')} with {frames} "
                             f"poses, but {samples} holds {int(rows.sum())} of it", where)
        if record.get("phase") == TRAINING:
            if frames < spec.parameters.F:
                raise InputError(f"records collection {number} of {record.get('diver')} with "
                                 f"{frames} poses, expected parameters.F ({spec.parameters.F}) "
                                 "poses per diver (resume with the F it was collected with)",
                                 where)
            diver = str(record.get("diver"))
            if diver not in training_names:
                raise InputError(f"records a training collection of {diver!r}, expected one of "
                                 f"{', '.join(training_names)}", where)
            carried.features_by_diver[diver] = adrs[rows][:frames]
            carried.collections[diver] = number
    last = int(numbers[-1])
    if last not in completed:
        rows = numbers == last
        index = np.flatnonzero(rows)[-1]
        heading = _float(data.extra.get("diver_heading"), index)
        north = _float(data.extra.get("diver_north"), index)
        east = _float(data.extra.get("diver_east"), index)
        position = (north, east) if math.isfinite(north) and math.isfinite(east) else None
        carried.partial = Partial(last, str(data.extra["phase"][index]), adrs[rows],
                                  heading, position)
    return _initial(carried, spec, trained)


def _float(column, index: int) -> float:
    if column is None:
        return math.nan
    try:
        return float(column[index]) if column[index] != "" else math.nan
    except ValueError:
        return math.nan


def _read_samples(samples: Path, carried: Carried):
    """The samples file's complete lines (a last line cut short by a kill is
    left out), read back with the dataset reader; None when it has no rows."""
    from perception.datasets import read_keypoint_csv

    try:
        if not samples.is_file():  # a FIFO would block
            raise InputError("is not a regular file (expected the samples file of a mission "
                             "log)", str(samples))
        data = samples.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot be read ({exc.strerror or exc})", str(samples)) from None
    lines = data[:data.rfind(b"\n") + 1]
    if lines.count(b"\n") < 2:
        return None
    carried.lines = lines
    import tempfile
    with tempfile.TemporaryDirectory() as scratch:  # the reader takes a file; read the whole lines
        whole = Path(scratch) / samples.name
        whole.write_bytes(lines)
        try:
            dataset = read_keypoint_csv(whole)
        except InputError as exc:
            raise InputError(str(exc).replace(str(whole), str(samples))) from None
    carried.rows = len(dataset)
    return dataset


def _initial(carried: Carried, spec, trained: bool) -> Carried:
    """Where the resumed mission begins (see :func:`load_resume`)."""
    if spec.framework == "online" and carried.models_dir is None and \
            len(carried.features_by_diver) >= spec.parameters.divers:
        carried.initial_state = next(
            (dest for s in spec.states.values() for outcome, dest in s.transitions.items()
             if outcome == "all_collected"), None)
        if not trained:  # the training round is over: identification checks everyone again
            carried.checked = []
    return carried


def resumed_models(carried: Carried, trainer):
    """The on-line models the interrupted mission saved, loaded by the trainer
    (every file checked against the manifest's hashes) after checking the
    manifest against the SHA-256 the log records; None when none were saved.

    Raises:
        InputError: the directory is gone, its manifest changed, or a file in
            it does not match its hash.
    """
    if carried.models_dir is None:
        return None
    directory = carried.models_dir
    directory = directory if directory.is_absolute() else carried.log.parent / directory
    manifest = directory / "manifest.json"
    where = str(carried.log)
    try:
        if not manifest.is_file():
            raise FileNotFoundError(f"no regular file {manifest.name}")
        digest = file_sha256(manifest)
    except (OSError, ValueError) as exc:
        raise InputError(f"records on-line models in {directory}, which cannot be read "
                         f"({getattr(exc, 'strerror', None) or exc})", where) from None
    if digest != carried.models_sha256:
        raise InputError(f"records on-line models whose manifest has SHA-256 "
                         f"{str(carried.models_sha256)[:16]}..., but {manifest} has "
                         f"{digest[:16]}...: the models changed after the mission saved them",
                         where)
    load = getattr(trainer, "load", None)
    if not callable(load):
        raise InputError(f"records saved on-line models, but this mission's trainer cannot "
                         "load models (expected the perception backend that saved them)", where)
    models = load(directory)
    carried.models_dir = directory
    return models


def restore(ctx, carried: Carried, models) -> None:
    """Give a resumed mission's context what :func:`load_resume` carried over
    (the engine's ``on_start``) and log it: the ``resumed_from`` record, then
    the completed collections (``collected``, carried) and saved models
    (``models``) again, so resuming this new log later finds them too."""
    t = ctx.elapsed
    ctx.log.record(RESUMED_RECORD, t, log=str(carried.log), samples=carried.rows,
                   collections={d: n for d, n in carried.collections.items()},
                   checked=[c.get("name") for c in carried.checked],
                   partial=None if carried.partial is None else {
                       "collection": carried.partial.collection, "phase": carried.partial.phase,
                       "poses": len(carried.partial.adrs)},
                   models=None if models is None else str(carried.models_dir),
                   target=carried.target, initial=carried.initial_state or ctx.spec.initial)
    ctx.collection_number = carried.next_collection - 1
    for diver, number in carried.collections.items():
        ctx.log.record(COLLECTED_RECORD, t, collection=number, diver=diver, phase=TRAINING,
                       frames=len(carried.features_by_diver[diver]), carried=True)
    ctx.features_by_diver = dict(carried.features_by_diver)
    if models is not None:
        ctx.models = models
        directory = carried.models_dir
        if ctx.store is not None:
            directory = Path(os.path.relpath(directory, ctx.store.log_path.parent))
        ctx.log.record(MODELS_RECORD, t, directory=str(directory),
                       manifest_sha256=carried.models_sha256, model=carried.model,
                       labels=list(models.labels), carried=True)
        ctx.set_target(carried.target or ctx.params.target or "random",
                       source=f"resumed from {carried.log}")
    elif carried.target is not None:
        ctx.target_request = carried.target  # trained again: the same target as before
    ctx.carried_checks = [ctx.checked_from_record(c) for c in carried.checked]
    ctx.carried_partial = carried.partial
