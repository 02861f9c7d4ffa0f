"""diverid's Python API: identify divers, train and load models, run missions, read logs.

A thin, documented facade over :mod:`perception` and :mod:`mission` (nothing
here re-implements them)::

    import diverid

    models = diverid.load_models("models")                    # the shipped, pre-trained set
    result = diverid.identify("frames.csv", models, subject="diver_2")
    print(result.label, f"{result.confidence:.2f}")            # None: nobody the models know
    run = diverid.run_mission("mission/missions/offline_scripted.yaml", log="run.jsonl")
    print(run.outcome, run.reason)
    records = diverid.read_log("run.jsonl")

Bad input (a file that does not parse, keypoints of the wrong shape, an
unknown model or subject) raises :class:`InputError`, whose message names
where and what was expected; nothing here prints a traceback of its own.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from perception.classifiers import ADRClassifier
from perception.datasets import KeypointDataset, read_keypoint_csv
from perception.errors import InputError
from perception.features import adr
from perception.filtering import PoseFilter
from perception.identify import Identification
from perception.keypoints import NUM_KEYPOINTS
from perception.model_names import MODEL_NAMES
from perception.models import ModelSet
from perception.params import PaperParams

__all__ = ["InputError", "Identification", "ModelSet", "ADRClassifier", "MissionRun", "MODEL_NAMES",
           "DEFAULT_MODEL", "load_models", "identify", "read_keypoints", "train", "run_mission",
           "read_log"]

#: The model :func:`identify` uses unless told (the missions' ``parameters.model`` default).
DEFAULT_MODEL = "All_NN_SVM"

PathLike = str | os.PathLike


def load_models(directory: PathLike = "models") -> ModelSet:
    """The model set saved in ``directory`` (``diverid train`` or :func:`train` wrote it).

    Raises:
        InputError: a missing, corrupt or incompatible models directory.
    """
    return ModelSet.load(directory)


def read_keypoints(path: PathLike) -> KeypointDataset:
    """A keypoint CSV (the format of :mod:`perception.datasets`) as aligned arrays.

    Raises:
        InputError: naming the file and row of the first problem.
    """
    return read_keypoint_csv(path)


def _frames_of(source, subject: str | None) -> tuple[np.ndarray, str]:
    """``(N, 17, 3)`` keypoints of one person from a CSV path, a dataset or an array."""
    if isinstance(source, (str, os.PathLike)):
        source = read_keypoint_csv(source)
    if isinstance(source, KeypointDataset):
        people = source.subjects
        if subject is None and len(people) != 1:
            raise InputError(f"holds {len(people)} people {people} (expected one, or pass subject=)",
                             source.source)
        subject = people[0] if subject is None else subject
        if subject not in people:
            raise InputError(f"has no subject {subject!r} (expected one of {people})", source.source)
        return source.keypoints[source.subject == subject], source.source
    if subject is not None:
        raise InputError("is a keypoint array, which has no subjects (expected subject=None)", "subject")
    try:
        array = np.asarray(source)
    except (TypeError, ValueError):  # ragged nested lists
        array = np.asarray(None)
    if array.ndim != 3 or array.shape[1:] != (NUM_KEYPOINTS, 3) or array.dtype.kind not in "fiu":
        raise InputError(f"has shape {array.shape} and type {array.dtype} (expected (N, {NUM_KEYPOINTS}, 3) "
                         "numbers: x, y in pixels and score of the COCO-17 keypoints of one person)",
                         "keypoints")
    return array.astype(float), "keypoints"


def identify(source, models: ModelSet | PathLike = "models", *, model: str = DEFAULT_MODEL,
             subject: str | None = None) -> Identification:
    """Who one person is, from their keypoints.

    The poses pass the paper's filter (frontal, upright, fully visible; the
    models' ``params.filter``), and the first ``params.identify.frames`` (F)
    kept ones make one decision, as in a mission.

    Args:
        source: ``(N, 17, 3)`` COCO-17 keypoints of one person (x, y in
            pixels, score; missing: NaN x/y, score 0), or a keypoint CSV path
            or :class:`~perception.datasets.KeypointDataset`.
        models: a :class:`ModelSet` or the directory to load it from.
        model: which of its models decides (:data:`MODEL_NAMES`).
        subject: the person to identify when the CSV holds several.

    Returns:
        An :class:`Identification`: ``label`` (None: none of the known
        people), ``confidence``, ``probabilities``, ``novelty``, ``frames``.

    Raises:
        InputError: bad keypoints or file, an unknown model or subject, or no
            pose passing the filter.
    """
    frames, where = _frames_of(source, subject)
    models = models if isinstance(models, ModelSet) else load_models(models)
    if model not in models.models:
        raise InputError(f"is {model!r} (expected one of {', '.join(models.names)})", "model")
    if np.isinf(frames[..., :2]).any() or not np.isfinite(frames[..., 2]).all():
        raise InputError("contain infinite values or NaN scores (expected finite x, y, score; NaN x/y "
                         "only for a missing keypoint)", where)
    kept = PoseFilter(models.params.filter).evaluate(frames).mask
    if not kept.any():
        raise InputError(f"none of the {len(frames)} poses passed the pose filter (expected frontal, "
                         "upright, fully visible people)", where)
    adrs = adr(frames[kept][:models.params.identify.frames])
    return models.identifier(model).identify(adrs)


def train(data: KeypointDataset | PathLike, *, params: PaperParams = PaperParams(), schedule: str = "fast",
          seed: int = 0, epochs: int | None = None, save_to: PathLike | None = None,
          progress: bool = False) -> ModelSet:
    """Train both embeddings and the 10 models on a labelled keypoint CSV or dataset.

    Wraps :func:`perception.training.train_all` (the same as ``diverid train``);
    ``save_to`` also writes the set there (:meth:`ModelSet.save`), loadable
    with :func:`load_models`.

    Raises:
        InputError: a bad CSV, or too few subjects, divers or poses.
    """
    from perception.training import train_all

    dataset = data if isinstance(data, KeypointDataset) else read_keypoint_csv(data)
    models = train_all(dataset, params, schedule, seed, epochs, progress=progress)
    if save_to is not None:
        models.save(save_to)
    return models


@dataclass
class MissionRun:
    """A finished mission: how it ended and what it decided.

    Attributes:
        outcome: ``success``, ``failure`` or ``aborted``.
        reason: a sentence saying why.
        duration: mission time in seconds.
        states: the states visited, in order.
        summary: the log's ``summary`` record (decisions, divers checked,
            time in each state, safe stop).
        log: where the JSON Lines log was written (None: not written).
    """

    outcome: str
    reason: str
    duration: float
    states: list[str]
    summary: dict = field(repr=False)
    log: Path | None = None

    @property
    def decisions(self) -> list[dict]:
        """The identity decisions, in order (diver, label, confidence, target, is_target)."""
        return list(self.summary.get("decisions") or [])


def run_mission(path: PathLike, overrides: Sequence[str] = (), *, log: PathLike | None = None) -> MissionRun:
    """Run a mission file to its end in this process (the simulator or the
    vehicle it names), as ``diverid run FILE --set KEY=VALUE ...`` does.

    Args:
        path: the mission YAML (e.g. ``mission/missions/offline.yaml``).
        overrides: ``key.path=value`` strings, as ``--set``.
        log: write the JSON Lines mission log there (read it with :func:`read_log`).

    Raises:
        InputError: the mission file or an override is invalid (every problem,
            each with file:line:column).
    """
    from mission.trials import run_mission as run_in_process

    log_path = Path(log) if log is not None else None
    engine, result = run_in_process(Path(path), list(overrides), log_path)
    summary = engine.summary()
    return MissionRun(result.outcome, result.reason, float(result.time), list(summary["states"]),
                      summary, log_path)


def read_log(path: PathLike) -> list[dict]:
    """The records of a mission's JSON Lines log, in order (``event``, ``t`` and
    the event's fields; the last is the ``summary``).

    Raises:
        InputError: a missing file, or a line that is not a JSON object (names the line).
    """
    from mission.log import read_log as read

    return read(path)
