"""A models directory as loading a mission sees it, without the mission's parts.

The model set (:func:`load_model_set`, loaded and hash-checked once per
process), the ``sim`` backends' models-directory check (:func:`model_check`)
and ``subjects.json``, which ties each label of the training set to its ANSUR
II person (:func:`load_subjects`; :mod:`mission.integration.models` writes
it). The loader's checks read these; they import no driver or integration
module.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

from perception.errors import InputError

#: Name of the label → ANSUR II subject file in a models directory.
SUBJECTS_FILE = "subjects.json"
SUBJECTS_FORMAT = "diverid-subjects"
SUBJECTS_VERSION = 1
#: The column of a synthetic keypoint dataset naming each row's ANSUR II person.
SUBJECT_COLUMN = "ansur_subject_id"

_CACHE: dict[tuple, object] = {}
_LOCK = threading.Lock()


def load_model_set(models_dir: Path):
    """The :class:`~perception.models.ModelSet` of a directory, loaded once per
    process (reloaded when its manifest changes)."""
    from perception.models import MANIFEST, ModelSet

    path = Path(models_dir).resolve()
    manifest = path / MANIFEST
    # the manifest is replaced atomically when a directory is rewritten: a new inode
    stat = manifest.stat() if manifest.is_file() else None
    key = (str(path), (stat.st_ino, stat.st_mtime_ns, stat.st_size) if stat else None)
    with _LOCK:
        if key not in _CACHE:
            _CACHE[key] = ModelSet.load(path)
        return _CACHE[key]


def model_check(models_dir: Path, model: str, framework: str) -> tuple[str, str] | None:
    """Models-directory check of the ``sim`` backend (see :data:`mission.spec.ModelCheck`).

    A directory that does not exist is left to the loader's preflight, which
    refuses it (:mod:`mission.wiring`). One that exists must be a models
    directory (``manifest.json``), for the online framework too (its models
    are trained on the pre-trained embeddings); the files themselves are
    checked when they are loaded, before anything moves.
    """
    from .declarations import manifest_model_check

    if not models_dir.exists():
        return None
    return manifest_model_check(models_dir, model, "offline")


def load_subjects(models_dir: str | Path) -> dict[str, dict]:
    """``{label: {"role", "ansur_subject_id"}}`` of a models directory.

    Raises:
        InputError: the file is missing or malformed (named with what was expected).
    """
    path = Path(models_dir) / SUBJECTS_FILE
    how = ("expected the label → ANSUR II subject file of the models; write it with "
           "`python -m mission.integration.models subjects TRAIN.csv MODELS_DIR`")
    if not path.is_file():
        raise InputError(f"is missing ({how})", str(path))
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"is not valid JSON ({exc}; {how})", str(path)) from None
    if not isinstance(document, dict) or document.get("format") != SUBJECTS_FORMAT \
            or document.get("version") != SUBJECTS_VERSION:
        raise InputError(f"is not a {SUBJECTS_FORMAT} file of version {SUBJECTS_VERSION} ({how})",
                         str(path))
    subjects = document.get("subjects")
    if not isinstance(subjects, dict) or not subjects:
        raise InputError("has no 'subjects' (expected label: {role, ansur_subject_id})", str(path))
    for label, entry in subjects.items():
        if not (isinstance(entry, dict) and isinstance(entry.get("ansur_subject_id"), int)
                and isinstance(entry.get("role"), str)):
            raise InputError(f"subjects.{label}: found {entry!r}, expected "
                             "{\"role\": str, \"ansur_subject_id\": int}", str(path))
    return subjects
