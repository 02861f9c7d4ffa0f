"""The on-disk keypoint dataset format, and its reader and writer.

Format (CSV, UTF-8, one row per detected person per frame)::

    frame,subject,role,session,width,height,nose_x,nose_y,nose_score,...,right_ankle_score

- ``frame``: integer frame index within the session (or any integer id).
- ``subject``: the person's label (any non-empty string).
- ``role``: ``diver`` or ``swimmer``.
- ``session``: a recording session label (camera, distance band, day …).
- ``width``, ``height``: image size in pixels (positive numbers).
- then, for each of the 17 COCO keypoints in COCO order, ``<name>_x``,
  ``<name>_y`` (pixels) and ``<name>_score`` (0–1). A missing keypoint has
  empty x and y and score 0.

Other columns may follow; the reader keeps them, as text, in
:attr:`KeypointDataset.extra` (the synthetic generator writes
``ansur_subject_id`` there) and nothing else depends on them. Any tool can
write this format; the reader checks every row and reports problems with
file and row number.
"""

from __future__ import annotations

import csv
import itertools
import operator
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .keypoints import COCO_KEYPOINTS, NUM_KEYPOINTS, as_keypoints

ROLES = ("diver", "swimmer")
META_COLUMNS = ("frame", "subject", "role", "session", "width", "height")
KEYPOINT_COLUMNS = tuple(f"{n}_{c}" for n in COCO_KEYPOINTS for c in ("x", "y", "score"))
HEADER = META_COLUMNS + KEYPOINT_COLUMNS


@dataclass
class KeypointDataset:
    """Rows of the dataset as aligned arrays (one entry per row)."""

    keypoints: np.ndarray  #: (N, 17, 3) float; missing = NaN x/y, score 0
    subject: np.ndarray  #: (N,) str
    role: np.ndarray  #: (N,) str, "diver" | "swimmer"
    session: np.ndarray  #: (N,) str
    frame: np.ndarray  #: (N,) int
    width: np.ndarray  #: (N,) float
    height: np.ndarray  #: (N,) float
    source: str = "<memory>"  #: where it came from, for messages
    #: Extra per-row columns by name, ``(N,)`` arrays, written after the format's columns.
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        self.keypoints = as_keypoints(self.keypoints)
        n = len(self.keypoints)
        for name in ("subject", "role", "session", "frame", "width", "height"):
            value = np.asarray(getattr(self, name))
            if value.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {value.shape}")
            setattr(self, name, value)
        extra = {}
        for name, value in dict(self.extra).items():
            if name in HEADER:
                raise ValueError(f"extra column {name!r} clashes with a column of the format")
            value = np.asarray(value)
            if value.shape != (n,):
                raise ValueError(f"extra column {name!r} must have shape ({n},), got {value.shape}")
            extra[name] = value
        self.extra = extra

    def __len__(self) -> int:
        return len(self.keypoints)

    @property
    def subjects(self) -> list[str]:
        """Distinct subject labels, sorted."""
        return sorted(set(self.subject.tolist()))

    def select(self, mask) -> "KeypointDataset":
        """Rows where ``mask`` (boolean or index array) holds."""
        return KeypointDataset(self.keypoints[mask], self.subject[mask], self.role[mask],
                               self.session[mask], self.frame[mask], self.width[mask],
                               self.height[mask], source=self.source,
                               extra={k: v[mask] for k, v in self.extra.items()})

    def divers_only(self) -> "KeypointDataset":
        return self.select(self.role == "diver")

    @staticmethod
    def concatenate(parts: list["KeypointDataset"]) -> "KeypointDataset":
        """Rows of all ``parts`` in order; extra columns kept if every part has them."""
        shared = set.intersection(*(set(p.extra) for p in parts)) if parts else set()
        return KeypointDataset(
            np.concatenate([p.keypoints for p in parts]),
            *(np.concatenate([getattr(p, f) for p in parts])
              for f in ("subject", "role", "session", "frame", "width", "height")),
            source=parts[0].source if parts else "<memory>",
            extra={k: np.concatenate([p.extra[k] for p in parts])
                   for k in sorted(shared, key=list(parts[0].extra).index)})


def _csv_cell(text: str) -> str:
    """``text`` as one CSV cell (quoted only when it has to be)."""
    if any(c in text for c in ',"\r\n'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _cells(values: np.ndarray) -> list[str]:
    """CSV cells of a column of labels (formatted once per distinct value)."""
    strings = values.astype(str)
    uniques, inverse = np.unique(strings, return_inverse=True)
    return np.array([_csv_cell(u) for u in uniques], dtype=object)[inverse.ravel()].tolist()


def write_keypoint_csv(path: str | os.PathLike, data: KeypointDataset, *, append: bool = False) -> None:
    """Write ``data`` to ``path`` in the dataset format.

    Extra columns (:attr:`KeypointDataset.extra`) follow the format's. With
    ``append=True`` rows are added to an existing file after checking that its
    header is this format's with the same extra columns (so one file can
    collect many recordings); a missing or empty file is created with a
    header.
    """
    path = Path(path)
    extra_names = tuple(data.extra)
    exists = append and path.exists() and path.stat().st_size > 0
    if exists:
        with path.open(newline="") as fh:
            header = tuple(h.strip() for h in next(csv.reader(fh), []))
        if header[:len(HEADER)] != HEADER:
            raise InputError("cannot append: the file's header is not the keypoint dataset "
                             f"format (expected it to start with {','.join(HEADER[:8])},...)",
                             str(path))
        if extra_names and header[len(HEADER):] != extra_names:
            raise InputError(f"cannot append: the file's extra columns are "
                             f"{list(header[len(HEADER):])} (expected {list(extra_names)})", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    # Numbers are rounded to 3 decimals and formatted a row at a time (%g drops
    # trailing zeros); a missing keypoint becomes empty x, y and score 0.
    kps = np.array(data.keypoints, dtype=float)
    missing = ~(np.isfinite(kps[..., 0]) & np.isfinite(kps[..., 1]))
    kps[missing] = (np.nan, np.nan, 0.0)
    kps[~np.isfinite(kps)] = np.nan
    numbers = np.round(kps.reshape(len(kps), 3 * NUM_KEYPOINTS), 3).tolist()
    number_format = ",".join(["%.10g"] * (3 * NUM_KEYPOINTS))
    sizes = np.round(np.stack([data.width, data.height], -1).astype(float), 3)
    sizes[~np.isfinite(sizes)] = np.nan
    meta = zip(np.asarray(data.frame).astype(int).tolist(), _cells(data.subject), _cells(data.role),
               _cells(data.session), sizes.tolist())
    extras = [_cells(data.extra[name]) for name in extra_names]
    extra_rows = zip(*extras) if extras else itertools.repeat(())
    with path.open("a" if exists else "w", newline="") as fh:
        if not exists:
            fh.write(",".join(_csv_cell(h) for h in HEADER + extra_names) + "\n")
        lines = []
        for (frame, subject, role, session, (width, height)), values, extra in zip(meta, numbers, extra_rows):
            size = f"{width:.10g},{height:.10g}".replace("nan", "")
            keypoints = (number_format % tuple(values)).replace("nan", "")
            lines.append(f"{frame},{subject},{role},{session},{size},{keypoints}"
                         + "".join("," + e for e in extra) + "\n")
        fh.writelines(lines)
        fh.flush()
        os.fsync(fh.fileno())


def read_keypoint_csv(path: str | os.PathLike, *, min_subjects: int = 1) -> KeypointDataset:
    """Read and validate a keypoint dataset file.

    Raises:
        InputError: naming the file, row (1-based, header = row 1) and column
            of the first problem: missing columns, empty file, non-numeric or
            non-finite values, non-positive image sizes, unknown roles, scores
            outside [0, 1], or fewer than ``min_subjects`` subjects.
    """
    path = Path(path)
    where = str(path)
    if not path.exists():
        raise InputError("no such file (expected a keypoint dataset CSV)", where)
    if path.is_dir():
        raise InputError("is a directory (expected a keypoint dataset CSV file)", where)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise InputError(f"not a UTF-8 text file ({exc.reason})", where) from None
    if not rows or not any(cell.strip() for cell in rows[0]):
        raise InputError("empty file (expected a header row: " + ",".join(HEADER[:8]) + ",...)", where)
    header = [h.strip() for h in rows[0]]
    missing_cols = [c for c in HEADER if c not in header]
    if missing_cols:
        shown = ", ".join(missing_cols[:5]) + (f" and {len(missing_cols) - 5} more" if len(missing_cols) > 5 else "")
        raise InputError(f"header lacks column(s) {shown} (see the keypoint dataset format)", f"{where}:1")
    body = [r for r in rows[1:] if any(cell.strip() for cell in r)]
    if not body:
        raise InputError("no data rows after the header", where)
    col = {name: header.index(name) for name in HEADER}
    extra_cols = {name: j for j, name in enumerate(header)
                  if name and name not in HEADER and name not in header[:j]}
    width_needed = len(header)
    body = [r if len(r) >= width_needed else r + [""] * (width_needed - len(r)) for r in body]
    # The vectorised reader handles well-formed files; on any doubt the
    # row-by-row reader runs and reports the first problem by row and column.
    parsed = _parse_rows_fast(body, col, extra_cols)
    if parsed is None:
        line_numbers = [i + 1 for i, r in enumerate(rows) if i > 0 and any(c.strip() for c in r)]
        parsed = _parse_rows_checked(body, col, extra_cols, line_numbers, where)
    kps, subject, role, session, frame, width, height, extra = parsed
    data = KeypointDataset(kps, subject, role, session, frame, width, height, source=where,
                           extra=extra)
    if len(data.subjects) < min_subjects:
        raise InputError(f"has {len(data.subjects)} subject(s) {data.subjects} "
                         f"(expected at least {min_subjects} to tell people apart)", where)
    return data


_NUMERIC_COLUMNS = ("frame", "width", "height") + KEYPOINT_COLUMNS


def _parse_rows_fast(body: list[list[str]], col: dict[str, int], extra_cols: dict[str, int]):
    """Parse well-formed rows with numpy; ``None`` if any row needs a closer look."""
    n = len(body)
    pick = operator.itemgetter(*(col[name] for name in _NUMERIC_COLUMNS))
    text = np.array([pick(r) for r in body], dtype=str).reshape(n, len(_NUMERIC_COLUMNS))
    empty = (text == "") | np.char.isspace(text)
    try:
        values = np.where(empty, "nan", text).astype(float)
    except ValueError:
        return None
    if (~np.isfinite(values) & ~empty).any() or empty[:, :3].any():
        return None
    frame, width, height = values[:, 0], values[:, 1], values[:, 2]
    if (frame != np.round(frame)).any() or np.abs(frame).max() > 2 ** 62 \
            or (width <= 0).any() or (height <= 0).any():
        return None
    kp = values[:, 3:].reshape(n, NUM_KEYPOINTS, 3)
    score = np.nan_to_num(kp[..., 2], nan=0.0)
    if ((score < 0) | (score > 1)).any() or (np.isnan(kp[..., 0]) != np.isnan(kp[..., 1])).any():
        return None
    labels = {name: np.char.strip(np.array([r[col[name]] for r in body], dtype=str))
              for name in ("subject", "role", "session")}
    role = np.char.lower(labels["role"])
    if (labels["subject"] == "").any() or not np.isin(role, ROLES).all():
        return None
    missing = np.isnan(kp[..., 0]) | (score == 0.0)
    kps = np.concatenate([kp[..., :2], score[..., None]], axis=-1)
    kps[missing] = (np.nan, np.nan, 0.0)
    extra = {name: np.char.strip(np.array([r[j] for r in body], dtype=str))
             for name, j in extra_cols.items()}
    return (kps, labels["subject"], role, labels["session"], frame.astype(int), width, height, extra)


def _parse_rows_checked(body: list[list[str]], col: dict[str, int], extra_cols: dict[str, int],
                        line_numbers: list[int], where: str):
    """Parse rows one by one, raising :class:`InputError` at the first problem."""
    n = len(body)
    kps = np.full((n, NUM_KEYPOINTS, 3), np.nan)
    frame = np.zeros(n, dtype=int)
    width = np.zeros(n)
    height = np.zeros(n)
    subject, role, session = [], [], []
    extra: dict[str, list[str]] = {name: [] for name in extra_cols}
    for i, (line, r) in enumerate(zip(line_numbers, body)):
        loc = f"{where}:{line}"

        def number(name: str, allow_empty: bool = False) -> float:
            text = r[col[name]].strip()
            if text == "" and allow_empty:
                return np.nan
            try:
                value = float(text)
            except ValueError:
                raise InputError(f"column {name!r} is {text!r} (expected a number)", loc) from None
            if not np.isfinite(value):
                raise InputError(f"column {name!r} is {text!r} (expected a finite number; "
                                 "leave x/y empty for a missing keypoint)", loc)
            return value

        f = number("frame")
        if f != int(f):
            raise InputError(f"column 'frame' is {r[col['frame']]!r} (expected an integer)", loc)
        if abs(f) > 2 ** 62:
            raise InputError(f"column 'frame' is {r[col['frame']]!r} (expected an integer "
                             "below 2**62)", loc)
        frame[i] = int(f)
        s = r[col["subject"]].strip()
        if not s:
            raise InputError("column 'subject' is empty (expected a subject label)", loc)
        subject.append(s)
        ro = r[col["role"]].strip().lower()
        if ro not in ROLES:
            raise InputError(f"column 'role' is {r[col['role']]!r} (expected 'diver' or 'swimmer')", loc)
        role.append(ro)
        session.append(r[col["session"]].strip())
        for name, j in extra_cols.items():
            extra[name].append(r[j].strip())
        for name, arr in (("width", width), ("height", height)):
            v = number(name)
            if v <= 0:
                raise InputError(f"column {name!r} is {v:g} (expected a positive image size in pixels)", loc)
            arr[i] = v
        for k, kp in enumerate(COCO_KEYPOINTS):
            x = number(f"{kp}_x", allow_empty=True)
            y = number(f"{kp}_y", allow_empty=True)
            sc = number(f"{kp}_score", allow_empty=True)
            if np.isnan(sc):
                sc = 0.0
            if not 0.0 <= sc <= 1.0:
                raise InputError(f"column '{kp}_score' is {sc:g} (expected a score in [0, 1])", loc)
            if np.isnan(x) != np.isnan(y):
                raise InputError(f"keypoint {kp!r} has only one of x/y (expected both or neither)", loc)
            if np.isnan(x) or sc == 0.0:
                kps[i, k] = (np.nan, np.nan, 0.0)
            else:
                kps[i, k] = (x, y, sc)
    return (kps, np.array(subject), np.array(role), np.array(session), frame, width, height,
            {name: np.array(values) for name, values in extra.items()})
