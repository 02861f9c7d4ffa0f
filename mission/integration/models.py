"""Trained models as the mission sees them, and the divers they know.

* :class:`ModelSetIdentity` — one model of a :class:`perception.models.ModelSet`
  as :class:`mission.ports.IdentityModels` (the offline framework's pre-trained
  models, or the online ones MODEL_TRAINING produces).
* :class:`OnlineTrainer` — :func:`perception.training.train_online_models` on
  the pre-trained embeddings as :class:`mission.ports.ModelTrainer`.
* ``subjects.json`` next to the models: which ANSUR II person each label of
  the training set is (:func:`write_subjects`, :func:`load_subjects`), so the
  simulator puts the very people the models were trained on in the water.

A mission whose models directory does not exist is refused by ``diverid
validate`` and ``run`` alike (never trained silently); ``models/README.md``
gives the three commands that make one.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from perception.errors import InputError

from ..model_files import (SUBJECT_COLUMN, SUBJECTS_FILE, SUBJECTS_FORMAT,  # noqa: F401 (re-exported)
                           SUBJECTS_VERSION, load_model_set, load_subjects, model_check)
from ..ports import Identification

FROM_MODELS = object()
"""Default of ``reject_novelty``: whatever the model set's parameters say."""



# --------------------------------------------------------------------------- adapters

class ModelSetIdentity:
    """One named model of a :class:`~perception.models.ModelSet` as identity models.

    Args:
        models: the trained set.
        name: which model (e.g. ``All_NN_SVM``).
        reject_threshold: open-set rejection: below this confidence the
            batch is "none of the known divers".
        reject_novelty: open-set rejection by distance, in calibration
            radii (None: off; default: the set's own
            :attr:`perception.params.IdentifyParams.reject_novelty`; see
            :mod:`perception.novelty`).
        method: how F frames become one decision (default: the set's
            :attr:`perception.params.IdentifyParams.method`).

    Attributes:
        labels: the people the model knows.
        max_frames: most frames a sequential decision gathers.
    """

    def __init__(self, models, name: str, reject_threshold: float, method: str | None = None,
                 reject_novelty: float | None | object = FROM_MODELS):
        changes = {"reject_threshold": reject_threshold}
        if reject_novelty is not FROM_MODELS:
            changes["reject_novelty"] = reject_novelty
        identify = dataclasses.replace(models.params.identify, **changes)
        self.model_set = models
        self.name = name
        self.identifier = models.identifier(name, identify, method)
        self.labels = list(self.identifier.labels)
        #: Most frames a sequential decision may gather (DATA_COLLECTION extends up to it).
        self.max_frames = identify.max_frames

    def identify(self, adrs: np.ndarray) -> Identification:
        """Identify the diver of an ``(F, 45)`` batch of filtered ADRs."""
        adrs = np.asarray(adrs, dtype=float)
        if len(adrs) == 0:
            return Identification(None, 0.0, {})
        return self.identifier.identify(adrs)

    def evidence(self) -> "StreamingEvidence":
        """An accumulator DATA_COLLECTION feeds as frames arrive (see mission.ports)."""
        return StreamingEvidence(self.identifier.evidence())


class StreamingEvidence:
    """:class:`perception.identify.Evidence` as the mission uses it: adding no frames is a
    no-op, and a decision before any frame is "nobody known" (the mission's port contract)."""

    def __init__(self, evidence):
        self._evidence = evidence

    def __len__(self) -> int:
        return len(self._evidence)

    def add(self, adrs: np.ndarray) -> None:
        if len(adrs):
            self._evidence.add(np.asarray(adrs, dtype=float))

    def identify(self) -> Identification:
        if not len(self._evidence):
            return Identification(None, 0.0, {})
        return self._evidence.identify()


class OnlineTrainer:
    """Trains Table II's online models in the water on the pre-trained embeddings.

    Args:
        pretrained: supplies the All and Diver embeddings.
        model: the online model the mission identifies with (e.g. ``All_NN_SVM``).
        reject_threshold: the trained models' open-set rejection threshold.
        seed: seed of the classifiers' random steps.
        reject_novelty: their open-set rejection by distance (None: off;
            default: the pre-trained set's).
    """

    def __init__(self, pretrained, model: str, reject_threshold: float, seed: int = 0,
                 reject_novelty: float | None | object = FROM_MODELS):
        self.pretrained = pretrained
        self.model = model
        self.reject_threshold = reject_threshold
        self.reject_novelty = reject_novelty
        self.seed = seed

    def train_online(self, features_by_diver: dict[str, np.ndarray]) -> ModelSetIdentity:
        """Train on ``{robot's name for a diver: (F, 45) ADRs}``."""
        from perception.training import train_online_models

        names = list(features_by_diver)
        adrs = np.concatenate([np.asarray(features_by_diver[n], dtype=float) for n in names])
        labels = np.concatenate([np.full(len(features_by_diver[n]), n) for n in names])
        trained = train_online_models(adrs, labels, self.pretrained, seed=self.seed)
        return self._identity(trained)

    def _identity(self, model_set) -> ModelSetIdentity:
        return ModelSetIdentity(model_set, self.model, self.reject_threshold,
                                reject_novelty=self.reject_novelty)

    def save(self, models: ModelSetIdentity, directory: Path) -> Path:
        """Write models :meth:`train_online` made as a models directory
        (:meth:`perception.models.ModelSet.save`: format 2, hashes in the manifest)."""
        return models.model_set.save(directory)

    def load(self, directory: Path) -> ModelSetIdentity:
        """The models :meth:`save` wrote, every file checked against its hash.

        Raises:
            InputError: naming the file that is missing, damaged or changed,
                or a set without this trainer's model.
        """
        from perception.models import ModelSet

        model_set = ModelSet.load(directory)
        if self.model not in model_set.models:
            raise InputError(f"holds no model {self.model} (it has {', '.join(model_set.models)})",
                             str(directory))
        return self._identity(model_set)


# --------------------------------------------------------------------------- loading

# --------------------------------------------------------------------------- subjects

def subjects_from_dataset(data) -> dict[str, dict]:
    """``{label: {"role", "ansur_subject_id"}}`` of a synthetic keypoint dataset.

    Raises:
        InputError: the dataset has no ``ansur_subject_id`` column, or a label
            maps to several people.
    """
    if SUBJECT_COLUMN not in data.extra:
        raise InputError(f"has no {SUBJECT_COLUMN} column (expected a dataset written by "
                         "'diverid synth', which records each row's ANSUR II person)", data.source)
    ids = np.asarray(data.extra[SUBJECT_COLUMN])
    subjects: dict[str, dict] = {}
    for label in sorted(set(data.subject.astype(str).tolist())):
        rows = data.subject.astype(str) == label
        people = sorted({int(float(v)) for v in ids[rows]})
        if len(people) != 1:
            raise InputError(f"maps {label!r} to {len(people)} ANSUR II subjects {people} "
                             "(expected exactly one)", f"{data.source}: {SUBJECT_COLUMN}")
        subjects[label] = {"role": str(data.role[rows][0]), "ansur_subject_id": people[0]}
    return subjects


def write_subjects(train_csv: str | Path, models_dir: str | Path) -> Path:
    """Write ``models_dir/subjects.json`` from the training set the models came from."""
    from perception.datasets import read_keypoint_csv

    data = read_keypoint_csv(train_csv, min_subjects=1)
    document = {"format": SUBJECTS_FORMAT, "version": SUBJECTS_VERSION,
                "source": Path(train_csv).name, "subjects": subjects_from_dataset(data)}
    path = Path(models_dir) / SUBJECTS_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------- first run

def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mission.integration.models subjects TRAIN.csv MODELS_DIR``."""
    parser = argparse.ArgumentParser(
        prog="python -m mission.integration.models",
        description="Write MODELS_DIR/subjects.json: the ANSUR II person of each label of "
                    "the training set the models were trained on.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("subjects", help="write subjects.json from the training CSV")
    p.add_argument("train_csv", type=Path, help="the training set (from diverid synth)")
    p.add_argument("models_dir", type=Path, help="the models directory (from diverid train)")
    args = parser.parse_args(argv)
    try:
        path = write_subjects(args.train_csv, args.models_dir)
    except InputError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    subjects = load_subjects(args.models_dir)
    print(f"{path}: {len(subjects)} subjects: " + ", ".join(
        f"{label}={entry['ansur_subject_id']}" for label, entry in subjects.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
