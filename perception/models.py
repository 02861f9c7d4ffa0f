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
                             ``window`` method or without rejection by distance.

Arrays are read with ``numpy.load(allow_pickle=False)``. Every shape and name
is checked on load; a missing, corrupt or mismatched file raises
:class:`~perception.errors.InputError` naming it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from .classifiers import HEAD_TYPES, MODEL_SPECS, TRAINING_SETS, ADRClassifier
from .embedding import EmbeddingModel
from .errors import InputError
from .features import NUM_ADRS
from .identify import METHODS, Identifier
from .novelty import ARRAY_KEYS as NOVELTY_ARRAYS, WindowNovelty, calibration_of
from .params import ClassifierParams, EmbeddingParams, FilterParams, IdentifyParams, PaperParams

MANIFEST = "manifest.json"
FORMAT = "diverid-models"
FORMAT_VERSION = 2
"""2: window heads, temperatures, chosen methods and the log-ADR open-set calibration."""
WINDOW_PREFIX = "window_"
TEMPERATURES = "temperatures"


def params_to_dict(params: PaperParams) -> dict:
    """JSON-ready nested dict of all parameters."""
    return json.loads(json.dumps(dataclasses.asdict(params)))


def params_from_dict(data: dict, where: str) -> PaperParams:
    """Inverse of :func:`params_to_dict`; InputError names an unknown or bad field."""
    if not isinstance(data, dict):
        raise InputError("'params' must be an object", where)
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
        values = dict(section)
        if key == "embedding" and "hidden_dims" in values:
            values["hidden_dims"] = tuple(values["hidden_dims"])
        try:
            parts[key] = cls(**values)
        except TypeError as exc:
            raise InputError(f"'params.{key}': {exc}", where) from None
    emb = parts["embedding"]
    if emb.input_dim != NUM_ADRS:
        raise InputError(f"'params.embedding.input_dim' is {emb.input_dim} (expected {NUM_ADRS} ADRs)", where)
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
        if directory.exists() and not directory.is_dir():
            raise InputError("exists and is not a directory (expected a models directory)", str(directory))
        directory.mkdir(parents=True, exist_ok=True)
        manifest = {"format": FORMAT, "version": FORMAT_VERSION, "params": params_to_dict(self.params),
                    "embeddings": {}, "models": {}, "info": self.info}
        for set_name, emb in self.embeddings.items():
            file = f"embedding_{set_name}.npz"
            np.savez_compressed(directory / file, **emb.to_arrays())
            manifest["embeddings"][set_name] = {"file": file}
        for name, model in self.models.items():
            file = f"{name}.npz"
            arrays = model.head.to_arrays()
            if calibration_of(model) is not None:
                arrays.update(model.novelty.to_arrays())
            if model.window_head is not None:
                arrays.update({WINDOW_PREFIX + k: v for k, v in model.window_head.to_arrays().items()})
            arrays[TEMPERATURES] = np.array([model.temperatures.get(m, np.nan) for m in METHODS])
            np.savez_compressed(directory / file, **arrays)
            emb_name = next((k for k, v in self.embeddings.items() if v is model.embedding), None)
            manifest["models"][name] = {"file": file, "head": model.head.kind, "embedding": emb_name,
                                        "method": model.method}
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
        if not directory.is_dir():
            raise InputError("no such models directory (expected the output of 'diverid train')",
                             str(directory))
        mpath = directory / MANIFEST
        where = str(mpath)
        if not mpath.is_file():
            raise InputError(f"missing {MANIFEST} (not a models directory written by 'diverid train')", where)
        try:
            manifest = json.loads(mpath.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"not valid JSON ({exc})", where) from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise InputError(f"'format' is {manifest.get('format') if isinstance(manifest, dict) else None!r} "
                             f"(expected {FORMAT!r})", where)
        if manifest.get("version") != FORMAT_VERSION:
            raise InputError(f"format version {manifest.get('version')!r} is not supported "
                             f"(expected {FORMAT_VERSION}; retrain with 'diverid train')", where)
        params = params_from_dict(manifest.get("params", {}), where)
        for key in ("embeddings", "models"):
            if not isinstance(manifest.get(key), dict):
                raise InputError(f"'{key}' must be an object", where)
        embeddings = {}
        for set_name, entry in manifest["embeddings"].items():
            if set_name not in TRAINING_SETS:
                raise InputError(f"unknown embedding {set_name!r} (expected one of {TRAINING_SETS})", where)
            path = _entry_file(directory, entry, f"embeddings.{set_name}", where)
            arrays = _load_arrays(path)
            try:
                embeddings[set_name] = EmbeddingModel.from_arrays(arrays, params.embedding)
            except ValueError as exc:
                raise InputError(f"{exc} (embedding network of {params.embedding})", str(path)) from None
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
                raise InputError(f"model {name!r} has head {kind!r} (expected {spec.head!r})", where)
            if spec.embedded != (emb_name is not None) or (emb_name is not None and emb_name not in embeddings):
                raise InputError(f"model {name!r} refers to embedding {emb_name!r} "
                                 f"(available: {sorted(embeddings)}; raw-ADR models use none)", where)
            arrays = _load_arrays(path)
            try:
                head = HEAD_TYPES[kind].from_arrays(arrays)
            except ValueError as exc:
                raise InputError(f"{exc} ({kind} head of {name})", str(path)) from None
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
                                  params.identify.frames, params.identify.window_samples)
            model.temperatures = _temperatures(arrays, name, path)
            method = entry.get("method")
            if method is not None and method not in METHODS:
                raise InputError(f"model {name!r} has decision method {method!r} (expected one of {METHODS} "
                                 "or null)", where)
            if method == "window" and window_head is None:
                raise InputError(f"model {name!r} chooses method 'window' but has no window head", where)
            model.method = method
            models[name] = model
        info = manifest.get("info", {})
        return cls(embeddings, models, params, info if isinstance(info, dict) else {})


def _window_head(arrays: dict, kind: str, head, n_features: int, name: str, path: Path):
    """The window head stored under ``window_*`` (None when absent), checked against the head."""
    window = {k[len(WINDOW_PREFIX):]: v for k, v in arrays.items() if k.startswith(WINDOW_PREFIX)}
    if not window:
        return None
    try:
        window_head = HEAD_TYPES[kind].from_arrays(window)
    except ValueError as exc:
        raise InputError(f"{exc} (window head of {name})", str(path)) from None
    if window_head.n_features_in_ != n_features:
        raise InputError(f"window head of {name!r} takes {window_head.n_features_in_} features "
                         f"(expected {n_features}: location and spread)", str(path))
    if list(window_head.classes_) != list(head.classes_):
        raise InputError(f"window head of {name!r} knows {list(window_head.classes_)} "
                         f"(expected the head's {list(head.classes_)})", str(path))
    return window_head


def _temperatures(arrays: dict, name: str, path: Path) -> dict[str, float]:
    if TEMPERATURES not in arrays:
        return {}
    values = np.asarray(arrays[TEMPERATURES])
    if values.shape != (len(METHODS),) or values.dtype.kind != "f":
        raise InputError(f"array {TEMPERATURES!r} of {name} has shape {values.shape} and type {values.dtype} "
                         f"(expected {len(METHODS)} floats, one per method {METHODS})", str(path))
    known = np.isfinite(values)
    if (values[known] <= 0).any() or np.isinf(values).any():
        raise InputError(f"array {TEMPERATURES!r} of {name} must hold positive numbers (NaN: uncalibrated)",
                         str(path))
    return {m: float(v) for m, v, ok in zip(METHODS, values, known) if ok}


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _entry_file(directory: Path, entry, key: str, where: str) -> Path:
    if not isinstance(entry, dict) or not isinstance(entry.get("file"), str):
        raise InputError(f"'{key}' must be an object with a 'file' name", where)
    name = entry["file"]
    if Path(name).name != name:
        raise InputError(f"'{key}.file' is {name!r} (expected a file name inside the directory)", where)
    path = directory / name
    if not path.is_file():
        raise InputError(f"missing model file (listed in {MANIFEST} as {key})", str(path))
    return path


def _load_arrays(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise InputError(f"corrupt model file ({type(exc).__name__}: {exc}; expected a numpy .npz archive)",
                         str(path)) from None
