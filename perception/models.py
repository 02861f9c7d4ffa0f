"""A trained set of identification models and its on-disk directory format.

A model directory holds plain arrays and JSON, never pickles, so loading one
cannot execute code::

    MODELS_DIR/
      manifest.json          format, version, parameters, file of every part, training summary
      embedding_All.npz      embedding network state (numpy arrays) + standardisation + centroids
      embedding_Diver.npz
      All_KNN.npz …          one file per model: its head's arrays (KNN samples, SVM support
                             vectors and Platt sigmoids, softmax-net weights), its window
                             head's (``window_*``), the temperature of every decision
                             method (``temperatures``, in :data:`perception.identify.METHODS`
                             order, NaN = uncalibrated) and the open-set distance
                             calibration (``novelty_*``, :mod:`perception.novelty`); the
                             manifest names the decision method chosen for it. Without
                             ``window_*`` or ``novelty_*`` a model loads without the
                             ``window`` method or without rejection by distance. The
                             linear-Gaussian likelihood of the log-ADRs is stored as
                             ``gaussian_*`` (:mod:`perception.gaussian`: per-person
                             coefficients and the shared precision the on-line models
                             keep); without it the model loads without the ``gaussian``
                             method.

Arrays are read with numpy's ``.npy`` reader and ``allow_pickle=False``. Every
name, type, shape and value is checked on load; a missing, corrupt or
mismatched file raises :class:`~perception.errors.InputError` naming it:

- each array's header is read before its data: only the arrays the format
  names, of their type (float32/float64 numbers, integers, booleans or text
  where the format has them — never complex numbers, objects or text for
  numbers), at most :data:`MAX_ARRAY_BYTES` (256 MiB) each as declared, in
  files of at most :data:`MAX_FILE_BYTES` (512 MiB); a small file cannot
  make the loader decompress a large array;
- numbers must be finite (NaN only where it means "unknown": the centroid of
  a person the open set has no windows of, an uncalibrated temperature) and
  at most :data:`MAX_ABS_VALUE` (1e12) in size; class labels sorted and
  unique; an SVM's RBF width must not make its kernel degenerate;
- the parameters in the manifest are checked field by field
  (:mod:`perception.params`);
- **integrity**: the manifest records the SHA-256 of every file it lists
  (``"sha256"`` beside ``"file"``), written by :meth:`ModelSet.save`; a file
  whose bytes differ (damaged, or edited — two labels swapped inside an
  ``.npz`` would otherwise make a mission name the wrong diver) is refused.
  This detects damage and edits of the ``.npz`` files, not a forger who
  rewrites the manifest too. A directory written before the hashes existed
  is refused with the two ways out: retrain it (``diverid train``), or, if
  you trust its files, record their hashes with
  ``python -m perception.models hash MODELS_DIR`` (:func:`write_hashes`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import re
import stat
import sys
import tokenize
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .classifiers import HEAD_TYPES, ADRClassifier
from .embedding import EmbeddingModel, state_shapes
from .errors import InputError
from .features import NUM_ADRS
from .gaussian import ARRAY_KINDS as GAUSSIAN_ARRAYS, LinearGaussian
from .identify import METHODS, Identifier, available
from .model_names import MODEL_SPECS, TRAINING_SETS
from .novelty import ARRAY_KEYS as NOVELTY_ARRAYS, ARRAY_KINDS as NOVELTY_ARRAY_KINDS, WindowNovelty, \
    calibration_of
from .params import (MAX_FRAMES, ClassifierParams, EmbeddingParams, FilterParams, IdentifyParams,
                     InvalidParameter, PaperParams)

MANIFEST = "manifest.json"
FORMAT = "diverid-models"
FORMAT_VERSION = 4
"""2: window heads, temperatures, chosen methods and the log-ADR open-set calibration;
3: the linear-Gaussian likelihood (``gaussian_*``) and the temperatures of the ``gaussian`` and
``combined`` methods; 4: the linear-Gaussian likelihood's shared precision
(``gaussian_precision``), which the on-line models keep (:meth:`LinearGaussian.with_means`).
On-line models made from version-3 files fit the covariance on the dive's frames instead."""
STORED_METHODS = {2: METHODS[:5], 3: METHODS, 4: METHODS}
"""The decision methods whose temperatures a model file of each readable version stores, in order."""
WINDOW_PREFIX = "window_"
GAUSSIAN_PREFIX = "gaussian_"
TEMPERATURES = "temperatures"
TEMPERATURE_LENGTHS = "temperature_lengths"
LENGTH_TEMPERATURES = "length_temperatures"
"""``(L, len(METHODS))`` temperatures at the window lengths ``temperature_lengths`` ``(L,)``."""
HASH = "sha256"
"""Key of a file's SHA-256 (hex) in its manifest entry."""

MAX_MANIFEST_BYTES = 16 << 20
MAX_FILE_BYTES = 512 << 20
"""Largest model file (compressed) the loader reads."""
MAX_ARRAY_BYTES = 256 << 20
"""Largest array, decompressed, as its ``.npy`` header declares it (a KNN of
~1.4 million 45-d float32 samples); checked before any data is decompressed."""
MAX_ARRAYS = 256
MAX_ABS_VALUE = 1e12
"""Largest magnitude of a stored number (trained models stay far below: their
largest, an open-set precision matrix, is ~2e4); beyond it products overflow."""

#: Type of every array of the format by name (window heads: ``window_`` + a head's
#: name): "f" float32/float64, "i" integer, "b" boolean, "U" text. Keep in step
#: with the ``to_arrays`` of the heads, embedding and novelty (the round-trip
#: tests fail when a new array is not listed).
HEAD_ARRAYS = {
    "knn": {"X": "f", "labels": "i", "k": "i", "classes": "U"},
    "svm": {"support_vectors": "f", "dual_coef": "f", "intercept": "f", "n_support": "i", "prob_a": "f",
            "prob_b": "f", "gamma": "f", "C": "f", "classes": "U"},
    "net": {"W1": "f", "b1": "f", "W2": "f", "b2": "f", "classes": "U"},
}
MODEL_ARRAYS = {**NOVELTY_ARRAY_KINDS, TEMPERATURES: "f", TEMPERATURE_LENGTHS: "i", LENGTH_TEMPERATURES: "f",
                **{GAUSSIAN_PREFIX + k: v for k, v in GAUSSIAN_ARRAYS.items()}}
EMBEDDING_ARRAYS = {"mean": "f", "scale": "f", "centroids": "f", "classes": "U"}
_NAN_MEANS_UNKNOWN = {"novelty_centroids", TEMPERATURES, LENGTH_TEMPERATURES}
_KIND_NAMES = {"f": "float32 or float64 numbers", "i": "integers", "b": "booleans", "U": "text"}


def params_to_dict(params: PaperParams) -> dict:
    """JSON-ready nested dict of all parameters."""
    return json.loads(json.dumps(dataclasses.asdict(params)))


def params_from_dict(data: dict, where: str) -> PaperParams:
    """Inverse of :func:`params_to_dict`; InputError names an unknown or bad field."""
    if not isinstance(data, dict):
        raise InputError("'params' must be an object", where)
    sections = ("filter", "embedding", "classifier", "identify")
    unknown = sorted(set(data) - set(sections))
    if unknown:
        raise InputError(f"'params' has unknown section {unknown[0]!r} (expected some of {list(sections)})",
                         where)
    parts = {}
    for key, cls in (("filter", FilterParams), ("embedding", EmbeddingParams),
                     ("classifier", ClassifierParams), ("identify", IdentifyParams)):
        section = data.get(key, {})
        if not isinstance(section, dict):
            raise InputError(f"'params.{key}' must be an object", where)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(section) - names)
        if unknown:
            raise InputError(f"'params.{key}' has unknown field {unknown[0]!r} "
                             f"(expected some of {sorted(names)})", where)
        try:  # every field's type, range and choices: checked by the dataclass (perception.params)
            parts[key] = cls(**section)
        except InvalidParameter as exc:
            raise InputError(f"'params.{key}.{exc.name}' is {_short(exc.value)} (expected {exc.expected})",
                             where) from None
        except TypeError as exc:
            raise InputError(f"'params.{key}': {exc}", where) from None
    return PaperParams(**parts)


class ModelSet:
    """Embeddings and named models trained together, plus how they were trained.

    Attributes:
        embeddings: ``{"All": EmbeddingModel, "Diver": EmbeddingModel}``.
        models: ``{name: ADRClassifier}`` — the 10 models, or the six
            on-line ones after :func:`perception.training.train_online_models`.
        params: the parameters they were trained with.
        info: training summary (filter counts, accuracies, subjects, schedule).
    """

    def __init__(self, embeddings: dict[str, EmbeddingModel], models: dict[str, ADRClassifier],
                 params: PaperParams = PaperParams(), info: dict | None = None):
        self.embeddings = dict(embeddings)
        self.models = dict(models)
        self.params = params
        self.info = dict(info or {})

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.models)

    @property
    def labels(self) -> tuple[str, ...]:
        """Every person any of the models knows, sorted."""
        return tuple(sorted({str(c) for m in self.models.values() for c in m.classes_}))

    def __getitem__(self, name: str) -> ADRClassifier:
        if name not in self.models:
            raise KeyError(f"no model {name!r} in this set; available: {', '.join(self.models)}")
        return self.models[name]

    def identifier(self, name: str, params: IdentifyParams | None = None,
                   method: str | None = None) -> Identifier:
        """An :class:`~perception.identify.Identifier` for model ``name``.

        ``.identify(adrs (F, 45)) -> Identification`` and ``.labels``.
        """
        return Identifier(self[name], params or self.params.identify, method)

    # -- persistence ----------------------------------------------------------------------
    def save(self, directory: str | os.PathLike) -> Path:
        """Write the set to ``directory`` (created if needed); returns its path."""
        directory = Path(directory)
        try:
            return self._save(directory)
        except OSError as exc:  # a parent that is a file, no permission, a full disk
            raise InputError(f"cannot be written ({exc.strerror or exc}; expected a models directory)",
                             str(directory)) from None

    def _save(self, directory: Path) -> Path:
        if directory.exists() and not directory.is_dir():
            raise InputError("exists and is not a directory (expected a models directory)", str(directory))
        directory.mkdir(parents=True, exist_ok=True)
        manifest = {"format": FORMAT, "version": FORMAT_VERSION, "params": params_to_dict(self.params),
                    "embeddings": {}, "models": {}, "info": self.info}
        for set_name, emb in self.embeddings.items():
            file = f"embedding_{set_name}.npz"
            manifest["embeddings"][set_name] = {"file": file, HASH: _write_npz(directory / file, emb.to_arrays())}
        for name, model in self.models.items():
            file = f"{name}.npz"
            arrays = model.head.to_arrays()
            if calibration_of(model) is not None:
                arrays.update(model.novelty.to_arrays())
            if model.window_head is not None:
                arrays.update({WINDOW_PREFIX + k: v for k, v in model.window_head.to_arrays().items()})
            if model.gaussian is not None:
                arrays.update({GAUSSIAN_PREFIX + k: v for k, v in model.gaussian.to_arrays().items()})
            arrays[TEMPERATURES] = np.array([model.temperatures.get(m, np.nan) for m in METHODS])
            if model.temperature_lengths:
                arrays[TEMPERATURE_LENGTHS] = np.asarray(model.temperature_lengths, dtype=np.int64)
                arrays[LENGTH_TEMPERATURES] = np.array(
                    [model.length_temperatures.get(m, (np.nan,) * len(model.temperature_lengths))
                     for m in METHODS], dtype=np.float64).T
            digest = _write_npz(directory / file, arrays)
            emb_name = next((k for k, v in self.embeddings.items() if v is model.embedding), None)
            manifest["models"][name] = {"file": file, "head": model.head.kind, "embedding": emb_name,
                                        "method": model.method, HASH: digest}
        tmp = directory / (MANIFEST + ".tmp")
        tmp.write_text(json.dumps(manifest, indent=2, default=_json_default) + "\n")
        tmp.replace(directory / MANIFEST)  # the manifest appears last, complete
        return directory

    @classmethod
    def load(cls, directory: str | os.PathLike) -> "ModelSet":
        """Read a models directory written by :meth:`save`.

        Raises:
            InputError: naming the directory or file that is missing, corrupt,
                of another format version, or inconsistent with the manifest.
        """
        directory = Path(directory)
        manifest, where = _read_manifest(directory)
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise InputError(f"'format' is {manifest.get('format') if isinstance(manifest, dict) else None!r} "
                             f"(expected {FORMAT!r})", where)
        version = manifest.get("version")
        if not isinstance(version, int) or isinstance(version, bool) or version not in STORED_METHODS:
            raise InputError(f"format version {_short(version)} is not supported "
                             f"(expected one of {sorted(STORED_METHODS)}; retrain with 'diverid train')", where)
        stored_methods = STORED_METHODS[version]
        params = params_from_dict(manifest.get("params", {}), where)
        for key in ("embeddings", "models"):
            if not isinstance(manifest.get(key), dict):
                raise InputError(f"'{key}' must be an object", where)
        info = _checked_info(manifest.get("info", {}), where)
        embeddings = {}
        embedding_arrays = {**EMBEDDING_ARRAYS, **{f"state/{k}": "f" for k in state_shapes(params.embedding)}}
        for set_name, entry in manifest["embeddings"].items():
            if set_name not in TRAINING_SETS:
                raise InputError(f"unknown embedding {set_name!r} (expected one of {TRAINING_SETS})", where)
            key = f"embeddings.{set_name}"
            path = _entry_file(directory, entry, key, where)
            arrays, digest = _load_arrays(path, embedding_arrays)
            try:
                embeddings[set_name] = EmbeddingModel.from_arrays(arrays, params.embedding)
            except ValueError as exc:
                raise InputError(f"{exc} (embedding network of {params.embedding})", str(path)) from None
            _check_digest(entry, digest, key, path, where)
        if not manifest["models"]:
            raise InputError("lists no models", where)
        models = {}
        for name, entry in manifest["models"].items():
            if name not in MODEL_SPECS:
                raise InputError(f"unknown model name {name!r} (expected one of {', '.join(MODEL_SPECS)})", where)
            path = _entry_file(directory, entry, f"models.{name}", where)
            kind, emb_name = entry.get("head"), entry.get("embedding")
            spec = MODEL_SPECS[name]
            if kind != spec.head:
                raise InputError(f"model {name!r} has head {_short(kind)} (expected {spec.head!r})", where)
            if spec.embedded != (emb_name is not None) or (emb_name is not None and (
                    not isinstance(emb_name, str) or emb_name not in embeddings)):
                raise InputError(f"model {name!r} refers to embedding {_short(emb_name)} "
                                 f"(available: {sorted(embeddings)}; raw-ADR models use none)", where)
            allowed = {**HEAD_ARRAYS[kind], **MODEL_ARRAYS,
                       **{WINDOW_PREFIX + k: v for k, v in HEAD_ARRAYS[kind].items()}}
            arrays, digest = _load_arrays(path, allowed)
            try:
                head = HEAD_TYPES[kind].from_arrays(arrays)
            except ValueError as exc:
                raise InputError(f"{exc} ({kind} head of {name})", str(path)) from None
            _check_kernel(head, f"the {kind} head of {name}", path)
            expected_dim = params.embedding.output_dim if emb_name else NUM_ADRS
            if head.n_features_in_ != expected_dim:
                raise InputError(f"model {name!r} takes {head.n_features_in_} features "
                                 f"(expected {expected_dim})", str(path))
            novelty = None
            if any(key in arrays for key in NOVELTY_ARRAYS):
                try:
                    novelty = WindowNovelty.from_arrays(arrays, NUM_ADRS, len(head.classes_))
                except ValueError as exc:
                    raise InputError(f"{exc} (open-set calibration of {name})", str(path)) from None
            window_head = _window_head(arrays, kind, head, 2 * expected_dim, name, path)
            model = ADRClassifier(head, embeddings.get(emb_name), name, novelty, window_head,
                                  params.identify.frames, params.identify.window_samples,
                                  gaussian=_gaussian(arrays, head, name, path, need_precision=version >= 4))
            model.temperatures = _temperatures(arrays, stored_methods, name, path)
            model.temperature_lengths, model.length_temperatures = _length_temperatures(
                arrays, stored_methods, name, path)
            method = entry.get("method")
            if method is not None and method not in stored_methods:
                raise InputError(f"model {name!r} has decision method {_short(method)} (expected one of "
                                 f"{stored_methods} or null)", where)
            if method is not None and not available(model, method):
                raise InputError(f"model {name!r} chooses method {method!r} but its file lacks what that "
                                 "method needs", where)
            if novelty is not None and novelty.frames_ > MAX_FRAMES:
                raise InputError(f"array 'novelty_frames' of {name} is {novelty.frames_} (expected at most "
                                 f"{MAX_FRAMES})", str(path))
            _check_digest(entry, digest, f"models.{name}", path, where)
            model.method = method
            models[name] = model
        return cls(embeddings, models, params, info)


def _window_head(arrays: dict, kind: str, head, n_features: int, name: str, path: Path):
    """The window head stored under ``window_*`` (None when absent), checked against the head."""
    window = {k[len(WINDOW_PREFIX):]: v for k, v in arrays.items() if k.startswith(WINDOW_PREFIX)}
    if not window:
        return None
    try:
        window_head = HEAD_TYPES[kind].from_arrays(window)
    except ValueError as exc:
        raise InputError(f"{exc} (window head of {name})", str(path)) from None
    _check_kernel(window_head, f"the window head of {name}", path)
    if window_head.n_features_in_ != n_features:
        raise InputError(f"window head of {name!r} takes {window_head.n_features_in_} features "
                         f"(expected {n_features}: location and spread)", str(path))
    _same_people(window_head, head, f"window head of {name!r}", path)
    return window_head


def _same_people(part, head, what: str, path: Path) -> None:
    """InputError unless a model's extra part (window head, linear Gaussian) knows the head's people."""
    if list(part.classes_) != list(head.classes_):
        raise InputError(f"{what} knows {list(part.classes_)} (expected the head's {list(head.classes_)})",
                         str(path))


def _gaussian(arrays: dict, head, name: str, path: Path, need_precision: bool) -> LinearGaussian | None:
    """The linear-Gaussian likelihood stored under ``gaussian_*`` (None when absent), checked."""
    parts = {k[len(GAUSSIAN_PREFIX):]: v for k, v in arrays.items() if k.startswith(GAUSSIAN_PREFIX)}
    if not parts:
        return None
    try:
        gaussian = LinearGaussian.from_arrays(parts, need_precision)
    except ValueError as exc:
        raise InputError(f"{exc} (linear-Gaussian likelihood of {name})", str(path)) from None
    _same_people(gaussian, head, f"the linear-Gaussian likelihood of {name!r}", path)
    return gaussian


def _temperatures(arrays: dict, methods: tuple[str, ...], name: str, path: Path) -> dict[str, float]:
    if TEMPERATURES not in arrays:
        return {}
    values = np.asarray(arrays[TEMPERATURES])
    if values.shape != (len(methods),) or values.dtype.kind != "f":
        raise InputError(f"array {TEMPERATURES!r} of {name} has shape {values.shape} and type {values.dtype} "
                         f"(expected {len(methods)} floats, one per method {methods})", str(path))
    known = _known_temperatures(values, TEMPERATURES, name, path)
    return {m: float(v) for m, v, ok in zip(methods, values, known) if ok}


def _known_temperatures(values: np.ndarray, key: str, name: str, path: Path) -> np.ndarray:
    """Which temperatures are calibrated (finite); refuses any that is not positive or NaN."""
    known = np.isfinite(values)
    if (values[known] <= 0).any() or np.isinf(values).any():
        raise InputError(f"array {key!r} of {name} must hold positive numbers (NaN: uncalibrated)", str(path))
    return known


def _length_temperatures(arrays: dict, methods: tuple[str, ...], name: str,
                         path: Path) -> tuple[tuple[int, ...], dict]:
    """``(lengths, {method: temperatures})`` of a model calibrated per window length (else empty)."""
    present = [key in arrays for key in (TEMPERATURE_LENGTHS, LENGTH_TEMPERATURES)]
    if not any(present):
        return (), {}
    if not all(present):
        raise InputError(f"{name} has only one of the arrays {TEMPERATURE_LENGTHS!r} and "
                         f"{LENGTH_TEMPERATURES!r} (expected both or neither)", str(path))
    lengths = np.asarray(arrays[TEMPERATURE_LENGTHS])
    values = np.asarray(arrays[LENGTH_TEMPERATURES])
    if (lengths.ndim != 1 or not len(lengths) or lengths.dtype.kind not in "iu" or (lengths < 1).any()
            or (np.diff(lengths) <= 0).any()):
        raise InputError(f"array {TEMPERATURE_LENGTHS!r} of {name} is {_short(lengths.tolist())} (expected "
                         "increasing window lengths of at least 1 frame)", str(path))
    if values.shape != (len(lengths), len(methods)) or values.dtype.kind != "f":
        raise InputError(f"array {LENGTH_TEMPERATURES!r} of {name} has shape {values.shape} and type "
                         f"{values.dtype} (expected {len(lengths)} x {len(methods)} floats: one row per "
                         f"window length, one column per method {methods})", str(path))
    known = _known_temperatures(values, LENGTH_TEMPERATURES, name, path)
    curves = {m: tuple(float(v) for v in values[:, j]) for j, m in enumerate(methods) if known[:, j].all()}
    return tuple(int(n) for n in lengths), curves


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _short(value, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a manifest may hold anything)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 5] + " ...)"


def _regular_size(path: Path, what: str, limit: int) -> int:
    """Size of ``path``; InputError unless it is a regular file of at most ``limit`` bytes."""
    try:
        info = path.stat()
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot be read ({getattr(exc, 'strerror', None) or exc}; expected {what})",
                         str(path)) from None
    if not stat.S_ISREG(info.st_mode):
        raise InputError(f"is not a regular file (expected {what})", str(path))
    if info.st_size > limit:
        raise InputError(f"is {info.st_size} bytes (expected {what} of at most {limit} bytes)", str(path))
    return info.st_size


def _read_manifest(directory: Path) -> tuple[object, str]:
    """The parsed manifest of ``directory`` and its path (for messages)."""
    try:
        is_dir = directory.is_dir()
    except (OSError, ValueError):
        is_dir = False
    if not is_dir:
        raise InputError("no such models directory (expected the output of 'diverid train')", str(directory))
    mpath = directory / MANIFEST
    where = str(mpath)
    if not mpath.exists():
        raise InputError(f"missing {MANIFEST} (not a models directory written by 'diverid train')", where)
    _regular_size(mpath, f"the {MANIFEST} of a models directory", MAX_MANIFEST_BYTES)
    try:
        return json.loads(mpath.read_bytes().decode("utf-8")), where
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not valid JSON ({exc})", where) from None
    except RecursionError:
        raise InputError("not valid JSON for a manifest (nested too deeply)", where) from None
    except ValueError as exc:  # e.g. an integer of thousands of digits
        raise InputError(f"not valid JSON for a manifest ({exc})", where) from None
    except OSError as exc:
        raise InputError(f"cannot be read ({exc.strerror or exc})", where) from None


def _checked_info(info, where: str) -> dict:
    """The manifest's training summary, checked where the tools read it."""
    if not isinstance(info, dict):
        raise InputError(f"'info' is {_short(info)} (expected an object: the training summary)", where)
    for key in ("embeddings", "models", "calibration", "filter", "subjects"):
        if key in info and not isinstance(info[key], dict):
            raise InputError(f"'info.{key}' is {_short(info[key])} (expected an object)", where)
    for key in ("embeddings", "models"):
        for name, entry in info.get(key, {}).items():
            if not isinstance(entry, dict):
                raise InputError(f"'info.{key}.{name}' is {_short(entry)} (expected an object)", where)
            accuracy = entry.get("train_accuracy")
            if accuracy is not None and (isinstance(accuracy, bool) or not isinstance(accuracy, (int, float))
                                         or not 0 <= accuracy <= 1):
                raise InputError(f"'info.{key}.{name}.train_accuracy' is {_short(accuracy)} (expected a "
                                 "number from 0 to 1, or null)", where)
    basis = info.get("calibration", {}).get("basis")
    if basis is not None and not isinstance(basis, str):
        raise InputError(f"'info.calibration.basis' is {_short(basis)} (expected text, or null)", where)
    return info


def _entry_file(directory: Path, entry, key: str, where: str) -> Path:
    if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
        raise InputError(f"'{key}' must be an object with a 'file' name", where)
    name = entry["file"]
    if Path(name).name != name or not name or "\x00" in name or len(name.encode("utf-8", "replace")) > 255:
        raise InputError(f"'{key}.file' is {_short(name)} (expected a file name inside the directory)", where)
    path = directory / name
    if not path.exists():
        raise InputError(f"missing model file (listed in {MANIFEST} as {key})", str(path))
    return path


def _check_digest(entry: dict, digest: str, key: str, path: Path, where: str) -> None:
    """InputError unless ``entry`` records ``digest``, the SHA-256 of the bytes just read."""
    recorded = entry.get(HASH)
    if recorded is None:
        raise InputError(f"'{key}' records no {HASH} of {path.name} (written before models directories "
                         "carried hashes): retrain with 'diverid train', or if you trust these files, "
                         f"record their hashes with: python -m perception.models hash {path.parent}", where)
    if not isinstance(recorded, str) or not re.fullmatch(r"[0-9a-f]{64}", recorded):
        raise InputError(f"'{key}.{HASH}' is {_short(recorded)} (expected 64 lowercase hex digits)", where)
    if recorded != digest:
        raise InputError(f"its SHA-256 is {digest[:16]}..., not the {recorded[:16]}... that {MANIFEST} "
                         "records: the file was damaged or changed after training (restore it or retrain)",
                         str(path))


def _write_npz(path: Path, arrays: dict) -> str:
    """Write ``arrays`` compressed to ``path``; returns the SHA-256 of the bytes written."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    data = buffer.getvalue()
    path.write_bytes(data)
    return hashlib.sha256(data).hexdigest()


def _read_header(fp):
    """``(shape, dtype)`` from an ``.npy`` member's header (its data is not read)."""
    version = np.lib.format.read_magic(fp)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(fp)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(fp)
    else:
        raise ValueError(f".npy format version {version} (expected 1.0 or 2.0)")
    return shape, dtype


_CORRUPT = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, ValueError, OSError, EOFError,
            NotImplementedError, RuntimeError, KeyError, UnicodeDecodeError, OverflowError,
            SyntaxError, tokenize.TokenError)  # (the last two: a damaged .npy header's text)


def _load_arrays(path: Path, allowed: dict[str, str]) -> tuple[dict[str, np.ndarray], str]:
    """The arrays of a model file, every one checked, and the SHA-256 of its bytes.

    ``allowed``: the array names this file may hold and their types (see
    :data:`HEAD_ARRAYS`). Each array's header is read and checked (name,
    type, declared size) before its data is decompressed.
    """
    _regular_size(path, "a model file", MAX_FILE_BYTES)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot be read ({exc.strerror or exc})", str(path)) from None
    arrays = {}
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            members = archive.infolist()
            if len(members) > MAX_ARRAYS:
                raise InputError(f"holds {len(members)} arrays (expected at most {MAX_ARRAYS})", str(path))
            for member in members:
                name = member.filename[:-4] if member.filename.endswith(".npy") else None
                if name not in allowed:
                    raise InputError(f"holds an unexpected array {member.filename!r} (expected some of "
                                     f"{sorted(allowed)})", str(path))
                if name in arrays:
                    raise InputError(f"holds array {name!r} twice", str(path))
                if member.file_size > MAX_ARRAY_BYTES + 4096:
                    raise InputError(f"array {name!r} is {member.file_size} bytes uncompressed (expected at "
                                     f"most {MAX_ARRAY_BYTES})", str(path))
                with archive.open(member) as fp:
                    shape, dtype = _read_header(fp)
                    header_bytes = fp.tell()
                kind = allowed[name]
                if dtype.hasobject or not _kind_fits(dtype, kind):
                    raise InputError(f"array {name!r} holds {dtype} (expected {_KIND_NAMES[kind]})", str(path))
                size = math.prod(shape) * dtype.itemsize
                if size > MAX_ARRAY_BYTES:
                    raise InputError(f"array {name!r} has shape {shape}: {size} bytes (expected at most "
                                     f"{MAX_ARRAY_BYTES})", str(path))
                if member.file_size != header_bytes + size:
                    raise InputError(f"array {name!r} declares {size} bytes of data but its member holds "
                                     f"{member.file_size - header_bytes} (a damaged .npz)", str(path))
                with archive.open(member) as fp:
                    arrays[name] = np.lib.format.read_array(fp, allow_pickle=False)
    except InputError:
        raise
    except _CORRUPT as exc:
        raise InputError(f"corrupt model file ({type(exc).__name__}: {exc}; expected a numpy .npz archive)",
                         str(path)) from None
    for name, array in arrays.items():
        _check_values(name, array, path)
    return arrays, hashlib.sha256(data).hexdigest()


def _kind_fits(dtype: np.dtype, kind: str) -> bool:
    if kind == "f":
        return dtype.kind == "f" and dtype.itemsize in (4, 8)
    if kind == "i":
        return dtype.kind in "iu"
    return dtype.kind == kind


def _check_values(name: str, array: np.ndarray, path: Path) -> None:
    """Finite numbers of sensible size; labels that are sorted, unique and not empty."""
    if array.dtype.kind == "f" and array.size:
        nan = np.isnan(array)
        if np.isinf(array).any() or (nan.any() and name not in _NAN_MEANS_UNKNOWN):
            raise InputError(f"array {name!r} contains NaN or infinite values", str(path))
        finite = array[~nan]
        if finite.size and np.abs(finite).max() > MAX_ABS_VALUE:
            raise InputError(f"array {name!r} holds {float(np.abs(finite).max()):g} (expected numbers of at "
                             f"most {MAX_ABS_VALUE:g} in size: a damaged model)", str(path))
    if array.dtype.kind in "iu" and array.size and np.abs(array.astype(np.float64)).max() > MAX_ABS_VALUE:
        raise InputError(f"array {name!r} holds {int(np.abs(array).max())} (expected integers of at most "
                         f"{MAX_ABS_VALUE:g})", str(path))
    if name.endswith("classes"):
        labels = array.tolist() if array.ndim == 1 else None
        if labels is None or not labels or any(not label.strip() for label in labels) \
                or labels != sorted(set(labels)):
            raise InputError(f"array {name!r} is {_short(labels if labels is not None else array.shape)} "
                             "(expected distinct, non-empty labels in sorted order)", str(path))


def _check_kernel(head, what: str, path: Path) -> None:
    """An SVM's RBF width must leave its kernel informative (not all 0 or all 1)."""
    if getattr(head, "kind", None) != "svm":
        return
    sv = head.support_vectors_[:200]
    d2 = np.sum((sv[:, None, :] - sv[None, :, :]) ** 2, axis=-1)
    typical = float(np.median(d2[d2 > 0])) if (d2 > 0).any() else 0.0
    scaled = head.gamma_ * typical
    if not head.gamma_ > 0 or typical == 0.0 or not 1e-12 <= scaled <= 700:
        raise InputError(f"{what} has RBF gamma {head.gamma_:g}: times the support vectors' typical squared "
                         f"distance {typical:g} that is {scaled:g} (expected 1e-12 to 700; beyond, every "
                         "kernel value is 0 or 1 and the SVM answers by its intercepts alone)", str(path))


def write_hashes(directory: str | os.PathLike) -> Path:
    """Record the SHA-256 of every file a models directory lists in its manifest.

    For a directory written before manifests carried hashes, once you trust
    its files (``python -m perception.models hash MODELS_DIR``). The
    directory is loaded afterwards; if it does not load, the old manifest is
    put back and the InputError raised.
    """
    directory = Path(directory)
    manifest, where = _read_manifest(directory)
    for key in ("embeddings", "models"):
        entries = manifest.get(key) if isinstance(manifest, dict) else None
        if not isinstance(entries, dict):
            raise InputError(f"'{key}' must be an object", where)
        for name, entry in entries.items():
            path = _entry_file(directory, entry, f"{key}.{name}", where)
            _regular_size(path, "a model file", MAX_FILE_BYTES)
            entry[HASH] = hashlib.sha256(path.read_bytes()).hexdigest()
    mpath = directory / MANIFEST
    old = mpath.read_bytes()
    tmp = directory / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2, default=_json_default) + "\n")
    tmp.replace(mpath)
    try:
        ModelSet.load(directory)
    except InputError:
        mpath.write_bytes(old)
        raise
    return mpath


def main(argv=None) -> int:
    """``python -m perception.models hash MODELS_DIR``: record the files' hashes (see :func:`write_hashes`)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m perception.models",
                                     description="Models-directory maintenance.")
    sub = parser.add_subparsers(dest="command", required=True)
    hash_parser = sub.add_parser("hash", help="record the SHA-256 of every file in the manifest (for a "
                                              "directory written before manifests carried hashes, once "
                                              "you trust its files)")
    hash_parser.add_argument("directory", type=Path, metavar="MODELS_DIR")
    args = parser.parse_args(argv)
    try:
        path = write_hashes(args.directory)
    except InputError as exc:
        print(exc, file=sys.stderr)
        return 2
    print(f"recorded the SHA-256 of every file in {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
