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

Other columns may follow and are ignored. Any tool can write this format; the
reader checks every row and reports problems with file and row number.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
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

    def __post_init__(self):
        self.keypoints = as_keypoints(self.keypoints)
        n = len(self.keypoints)
        for name in ("subject", "role", "session", "frame", "width", "height"):
            value = np.asarray(getattr(self, name))
            if value.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {value.shape}")
            setattr(self, name, value)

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
                               self.height[mask], source=self.source)

    def divers_only(self) -> "KeypointDataset":
        return self.select(self.role == "diver")

    @staticmethod
    def concatenate(parts: list["KeypointDataset"]) -> "KeypointDataset":
        return KeypointDataset(
            np.concatenate([p.keypoints for p in parts]),
            *(np.concatenate([getattr(p, f) for p in parts])
              for f in ("subject", "role", "session", "frame", "width", "height")),
            source=parts[0].source if parts else "<memory>")


def _format_number(value: float) -> str:
    return "" if not np.isfinite(value) else f"{value:.3f}".rstrip("0").rstrip(".")


def write_keypoint_csv(path: str | os.PathLike, data: KeypointDataset, *, append: bool = False) -> None:
    """Write ``data`` to ``path`` in the dataset format.

    With ``append=True`` rows are added to an existing file after checking
    that its header is this format's (so one file can collect many
    recordings); a missing or empty file is created with a header.
    """
    path = Path(path)
    exists = append and path.exists() and path.stat().st_size > 0
    if exists:
        with path.open(newline="") as fh:
            header = next(csv.reader(fh), [])
        if tuple(header[:len(HEADER)]) != HEADER:
            raise InputError("cannot append: the file's header is not the keypoint dataset "
                             f"format (expected it to start with {','.join(HEADER[:8])},...)",
                             str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    kps = data.keypoints
    missing = ~(np.isfinite(kps[..., 0]) & np.isfinite(kps[..., 1]))
    with path.open("a" if exists else "w", newline="") as fh:
        writer = csv.writer(fh)
        if not exists:
            writer.writerow(HEADER)
        for i in range(len(data)):
            row = [int(data.frame[i]), data.subject[i], data.role[i], data.session[i],
                   _format_number(float(data.width[i])), _format_number(float(data.height[i]))]
            for k in range(NUM_KEYPOINTS):
                if missing[i, k]:
                    row += ["", "", "0"]
                else:
                    row += [_format_number(kps[i, k, 0]), _format_number(kps[i, k, 1]),
                            _format_number(kps[i, k, 2])]
            writer.writerow(row)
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
    n = len(body)
    kps = np.full((n, NUM_KEYPOINTS, 3), np.nan)
    frame = np.zeros(n, dtype=int)
    width = np.zeros(n)
    height = np.zeros(n)
    subject, role, session = [], [], []
    line_numbers = [i + 1 for i, r in enumerate(rows) if i > 0 and any(c.strip() for c in r)]
    for i, (line, r) in enumerate(zip(line_numbers, body)):
        loc = f"{where}:{line}"
        if len(r) < len(header):
            r = r + [""] * (len(header) - len(r))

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
    data = KeypointDataset(kps, np.array(subject), np.array(role), np.array(session),
                           frame, width, height, source=where)
    if len(data.subjects) < min_subjects:
        raise InputError(f"has {len(data.subjects)} subject(s) {data.subjects} "
                         f"(expected at least {min_subjects} to tell people apart)", where)
    return data
