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
write this format (a UTF-8 byte-order mark before the header is accepted,
cells are quoted as in RFC 4180); the reader checks every row and reports
problems with file and row number. Limits: a cell holds at most
:data:`MAX_CELL_CHARS` (4,096) characters and a row at most
:data:`BLOCK_BYTES` (4 MiB); the file must be a regular file (not a FIFO or
device, which could block forever).
"""

from __future__ import annotations

import csv
import itertools
import operator
import os
import stat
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
    if path.exists() or path.is_symlink():
        _check_regular_file(path, str(path))  # a FIFO would block, a directory cannot be written
    exists = append and path.exists() and path.stat().st_size > 0
    if exists:
        with path.open("rb") as fh:
            header = tuple(h.strip() for h in _read_header_cells(fh, str(path)))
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

    The file is read as a stream of blocks (:data:`BLOCK_BYTES`) and parsed
    with numpy, so memory stays near the size of the arrays it returns (10⁶
    rows, 420 MB of text: 9 s and 0.87 GB peak on a loaded 2-core machine;
    ``benchmarks/bench_datasets.py``).
    Quoted cells (labels with commas, quotes or line breaks) are read with
    Python's :mod:`csv` module from the first block that has one. A UTF-8
    byte-order mark at the start is accepted.

    Raises:
        InputError: naming the file, row (1-based, header = row 1; the line
            a row starts on) and column of the first problem: not a regular
            file (a directory, FIFO or device), missing columns, empty file,
            text that is not UTF-8 or holds NUL bytes, an unterminated quote,
            a cell longer than :data:`MAX_CELL_CHARS` characters or a row
            longer than :data:`BLOCK_BYTES`, non-numeric or non-finite
            values, non-positive image sizes, unknown roles, scores outside
            [0, 1], or fewer than ``min_subjects`` subjects.
    """
    path = Path(path)
    where = str(path)
    _check_regular_file(path, where)
    try:
        fh = path.open("rb")
    except OSError as exc:
        raise InputError(f"cannot be read ({exc.strerror or exc})", where) from None
    try:
        with fh:
            rows = _read_rows(fh, where)
    except OSError as exc:  # an I/O error part-way (a failing disk, a vanished network share)
        raise InputError(f"cannot be read ({exc.strerror or exc})", where) from None
    if not rows.n:
        raise InputError("no data rows after the header", where)
    kps, subject, role, session, frame, width, height, extra = rows.result()
    data = KeypointDataset(kps, subject, role, session, frame, width, height, source=where,
                           extra=extra)
    if len(data.subjects) < min_subjects:
        raise InputError(f"has {len(data.subjects)} subject(s) {data.subjects} "
                         f"(expected at least {min_subjects} to tell people apart)", where)
    return data


def _read_rows(fh, where: str) -> "_Accumulator":
    """Every data row of an open dataset file, parsed and checked."""
    size = os.fstat(fh.fileno()).st_size
    header = _read_header(fh, where)
    col = {name: header.index(name) for name in HEADER}
    extra_cols = {name: j for j, name in enumerate(header)
                  if name and name not in HEADER and name not in header[:j]}
    rows = _Accumulator(size, list(extra_cols))
    blocks = _blocks(fh, where, first_line=2)
    for block, line in blocks:
        if b'"' in block:  # quoted cells may span lines: the csv module reads the rest
            _read_quoted(itertools.chain([(block, line)], blocks), header, col, extra_cols,
                         rows, where)
            break
        parsed = _parse_block_fast(block, len(header), col, extra_cols)
        if parsed is None:  # short rows, blank lines, long cells or a bad value: row by row
            cells = [text.split(",") for text in block.decode("utf-8").split("\n")[:-1]]
            parsed = _parse_rows(cells, list(range(line, line + len(cells))), len(header), col,
                                 extra_cols, where)
        rows.add(parsed, fh.tell())
    return rows


MAX_CELL_CHARS = 4096
"""Longest cell the reader accepts, in characters (labels and numbers are far
shorter: a longer one is a damaged file, such as an unterminated quote)."""
BLOCK_BYTES = 4 << 20
"""The reader's block size, and so the longest row it accepts (4 MiB)."""
_ROWS_PER_CHUNK = 20_000  # rows the csv-module path parses at a time


def _check_regular_file(path: Path, where: str) -> None:
    """InputError unless ``path`` is an existing regular file (a FIFO would block forever)."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise InputError("no such file (expected a keypoint dataset CSV)", where) from None
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot be read ({getattr(exc, 'strerror', None) or exc}; expected a keypoint "
                         "dataset CSV)", where) from None
    if stat.S_ISDIR(mode):
        raise InputError("is a directory (expected a keypoint dataset CSV file)", where)
    if not stat.S_ISREG(mode):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
        raise InputError(f"is {kind}, not a regular file (expected a keypoint dataset CSV file)", where)


def _decode(data: bytes, line: int, where: str) -> str:
    """``data`` as UTF-8 text; InputError names the row of the first bad byte or NUL."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        row = line + data.count(b"\n", 0, exc.start)
        raise InputError(f"not a UTF-8 text file ({exc.reason})", f"{where}:{row}") from None
    if "\x00" in text:
        row = line + text.count("\n", 0, text.index("\x00"))
        raise InputError("contains a NUL byte (expected UTF-8 text)", f"{where}:{row}")
    return text


def _read_header_cells(fh, where: str) -> list[str]:
    """The cells of the first row (a UTF-8 byte-order mark before it is skipped)."""
    first = fh.readline(BLOCK_BYTES + 1)
    if len(first) > BLOCK_BYTES:
        raise InputError(f"the header row is longer than {BLOCK_BYTES} bytes (expected a keypoint "
                         "dataset CSV: " + ",".join(HEADER[:8]) + ",...)", f"{where}:1")
    if first.startswith(b"\xef\xbb\xbf"):  # Excel and other tools write one
        first = first[3:]
    text = _decode(first, 1, where)
    try:
        return next(csv.reader([text], strict=True), [])
    except csv.Error as exc:
        raise InputError(f"the header row is not valid CSV ({exc})", f"{where}:1") from None


def _read_header(fh, where: str) -> list[str]:
    """The header row's column names, checked to name every column of the format."""
    header = _read_header_cells(fh, where)
    if not any(cell.strip() for cell in header):
        raise InputError("empty file (expected a header row: " + ",".join(HEADER[:8]) + ",...)", where)
    header = [h.strip() for h in header]
    missing_cols = [c for c in HEADER if c not in header]
    if missing_cols:
        shown = ", ".join(missing_cols[:5]) + (f" and {len(missing_cols) - 5} more" if len(missing_cols) > 5 else "")
        raise InputError(f"header lacks column(s) {shown} (see the keypoint dataset format)", f"{where}:1")
    return header


def _blocks(fh, where: str, first_line: int):
    """``(bytes, number of its first line)``: blocks of whole lines, each ending in a newline.

    CRLF line ends become LF; every block is checked to be UTF-8 without NUL bytes.
    """
    line, rest = first_line, b""
    while True:
        data = fh.read(BLOCK_BYTES)
        buf = rest + data
        if not buf:
            return
        if data:
            cut = buf.rfind(b"\n") + 1
            if not cut:
                if len(buf) > BLOCK_BYTES:
                    raise InputError(f"a row longer than {BLOCK_BYTES} bytes (expected one pose per row)",
                                     f"{where}:{line}")
                rest = buf
                continue
            block, rest = buf[:cut], buf[cut:]
        else:  # end of file: the last line may lack its newline
            block, rest = (buf if buf.endswith(b"\n") else buf + b"\n"), b""
        if b"\r" in block:
            block = block.replace(b"\r\n", b"\n")
        if not block.isascii() or b"\x00" in block:
            _decode(block, line, where)
        yield block, line
        line += block.count(b"\n")


def _too_long(name: str, chars: int, location: str) -> InputError:
    return InputError(f"column {name!r} has a cell of {chars} characters (expected at most "
                      f"{MAX_CELL_CHARS})", location)


def _first_long_cell(rows, header: list[str]):
    """``(row index, column name, characters)`` of the first over-long cell; index len(rows) if none."""
    for i, r in enumerate(rows):
        for j, cell in enumerate(r):
            if len(cell) > MAX_CELL_CHARS:
                return i, (header[j] if j < len(header) and header[j] else f"number {j + 1}"), len(cell)
    return len(rows), None, 0


def _parse_rows(rows: list[list[str]], line_numbers: list[int], header_len: int, col, extra_cols,
                where: str):
    """Parse csv-module rows (blank ones skipped, short ones padded), row by row on any doubt."""
    header = [""] * header_len
    for name, j in {**col, **extra_cols}.items():
        header[j] = name
    long_row, long_name, long_chars = _first_long_cell(rows, header)
    if long_name is not None:  # the rows before it first: the first problem is the one reported
        _parse_rows(rows[:long_row], line_numbers[:long_row], header_len, col, extra_cols, where)
        raise _too_long(long_name, long_chars, f"{where}:{line_numbers[long_row]}")
    keep = [i for i, r in enumerate(rows) if any(cell.strip() for cell in r)]
    body = [rows[i] if len(rows[i]) >= header_len else rows[i] + [""] * (header_len - len(rows[i]))
            for i in keep]
    if not body:
        return None
    parsed = _parse_rows_fast(body, col, extra_cols)
    if parsed is None:
        parsed = _parse_rows_checked(body, col, extra_cols, [line_numbers[i] for i in keep], where)
    return parsed


def _split_lines(block: bytes) -> list[str]:
    """The lines of a block, each ending in a newline, as the csv module reads them."""
    return [line + "\n" for line in block.decode("utf-8").split("\n")[:-1]]


def _read_quoted(blocks, header: list[str], col, extra_cols, rows: "_Accumulator", where: str) -> None:
    """Read the remaining blocks with the csv module (strict quoting), in chunks of rows."""
    blocks = iter(blocks)
    first = next(blocks, None)
    if first is None:
        return

    def lines():
        yield from _split_lines(first[0])
        for block, _ in blocks:
            yield from _split_lines(block)

    reader = csv.reader(lines(), strict=True)
    base = first[1] - 1  # reader.line_num counts the lines read after this one
    chunk, starts = [], []

    def flush():
        rows.add(_parse_rows(chunk, starts, len(header), col, extra_cols, where), None)
        chunk.clear()
        starts.clear()

    while True:
        start = base + reader.line_num + 1
        try:
            row = next(reader, None)
        except csv.Error as exc:
            flush()  # a bad value in an earlier row is the first problem
            text, location = str(exc), f"{where}:{start}"
            if "field larger than field limit" in text:
                raise InputError(f"a cell longer than {csv.field_size_limit()} characters (expected at most "
                                 f"{MAX_CELL_CHARS}; an unterminated quote makes a cell run on over the "
                                 "rows that follow)", location) from None
            if "unexpected end of data" in text:
                raise InputError('a quote (") opened on this row is never closed (expected a closing '
                                 "quote before the end of the file)", location) from None
            raise InputError(f"not valid CSV ({text}; a quote inside a quoted cell is written twice: \"\")",
                             location) from None
        if row is None:
            flush()
            return
        chunk.append(row)
        starts.append(start)
        if len(chunk) >= _ROWS_PER_CHUNK:
            flush()


_POW10 = 10.0 ** np.arange(19)
_MAX_DIGITS = 15  # then mantissa / 10**decimals is exactly float(text) (both exact in float64)


def _gather(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray, width: int):
    """``(cells (M, width) uint8 zero-padded, inside (M, width) bool)``."""
    offsets = np.arange(width)
    inside = offsets < lengths[:, None]
    chars = np.where(inside, buf[np.minimum(starts[:, None] + offsets, len(buf) - 1)], 0)
    return chars.astype(np.uint8), inside


def _scan_numbers(padded: np.ndarray, starts: np.ndarray, lengths: np.ndarray, width: int, dtype):
    """Character scan of cells: ``(mantissa, digits, points, decimals, odd)`` per cell."""
    m = len(starts)
    mantissa = np.zeros(m, dtype=dtype)
    n_digits = np.zeros(m, dtype=np.int16)
    n_dots = np.zeros(m, dtype=np.int16)
    decimals = np.zeros(m, dtype=np.int16)
    odd = lengths > width
    for j in range(width):  # one character position of every cell at a time
        inside = lengths > j
        chars = np.take(padded, starts + j)
        digit = chars - np.uint8(48)
        is_digit = digit < 10
        is_digit &= inside
        is_dot = chars == 46
        is_dot &= inside
        valid = is_digit | is_dot
        if j == 0:
            valid |= (chars == 45) | (chars == 43)  # a leading sign
        odd |= inside & ~valid
        ones = is_digit.view(np.uint8)  # mantissa = 10 mantissa + digit where a digit
        mantissa *= ones * np.uint8(9) + np.uint8(1)
        mantissa += digit * ones
        n_digits += is_digit
        decimals += is_digit & (n_dots > 0)
        n_dots += is_dot
    return mantissa, n_digits, n_dots, decimals, odd


def _numbers(buf: np.ndarray, block: bytes, starts: np.ndarray, ends: np.ndarray):
    """Cells ``block[starts:ends]`` as floats: ``(values, empty)``, or None if one is not a number.

    Plain decimals (``-12.345``: a sign, at most 15 digits, one point) are
    parsed with numpy, exactly as :func:`float` parses them (the mantissa and
    the power of ten are exact in float64, so their quotient is correctly
    rounded); any other cell (exponents, spaces, ``nan`` …) by :func:`float`
    itself. Empty and blank cells are NaN and ``empty``.
    """
    lengths = (ends - starts).astype(np.int32)
    empty = lengths == 0
    if not len(starts) or empty.all():
        return np.full(len(starts), np.nan), empty
    width = min(int(lengths.max()), _MAX_DIGITS + 2)
    padded = np.concatenate([buf, np.zeros(width, dtype=np.uint8)])  # no index runs past the end
    # int32 holds 9 digits (the common case, and fast); longer mantissas are scanned again in int64
    mantissa, n_digits, n_dots, decimals, odd = _scan_numbers(padded, starts, lengths, width, np.int32)
    mantissa = mantissa.astype(np.float64)
    simple = ~odd & (n_digits >= 1) & (n_dots <= 1)
    longer = simple & (n_digits > 9)
    if longer.any():
        rows = np.flatnonzero(longer)
        mantissa[rows] = _scan_numbers(padded, starts[rows], lengths[rows], width, np.int64)[0]
        simple &= n_digits <= _MAX_DIGITS
    values = mantissa / _POW10[np.minimum(decimals, len(_POW10) - 1)]
    negative = buf[starts] == 45
    if negative.any():
        values[negative] *= -1.0
    if not simple.all():
        values[~simple] = np.nan
    for i in np.flatnonzero(~simple & ~empty).tolist():
        text = block[starts[i]:ends[i]].decode("utf-8").strip()
        if not text:
            empty[i] = True
            continue
        try:
            values[i] = float(text)
        except ValueError:
            return None
    return values, empty


def _texts(buf: np.ndarray, block: bytes, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Cells ``block[starts:ends]`` as stripped strings (numpy for short ASCII cells)."""
    lengths = ends - starts
    width = int(lengths.max()) if len(lengths) else 0
    if width <= 64:
        chars, _ = _gather(buf, starts, lengths, max(width, 1))
        if not (chars >= 128).any():  # ASCII: numpy decodes it (NUL bytes were refused)
            return np.char.strip(np.ascontiguousarray(chars).view(f"S{chars.shape[1]}")[:, 0].astype(str))
    return np.array([block[s:e].decode("utf-8").strip() for s, e in zip(starts.tolist(), ends.tolist())],
                    dtype=str)


def _parse_block_fast(block: bytes, n_cols: int, col: dict[str, int], extra_cols: dict[str, int]):
    """Parse a quote-free block of whole rows with numpy; None if any row needs a closer look."""
    buf = np.frombuffer(block, dtype=np.uint8)
    seps = np.flatnonzero((buf == 44) | (buf == 10))
    if len(seps) % n_cols:
        return None
    n = len(seps) // n_cols
    seps = seps.reshape(n, n_cols)
    newline = buf[seps] == 10
    if not newline[:, -1].all() or newline[:, :-1].any():  # a row with too few or too many cells
        return None
    starts = np.empty_like(seps)
    starts[:, 1:] = seps[:, :-1] + 1
    starts[1:, 0] = seps[:-1, -1] + 1
    starts[0, 0] = 0
    if (seps - starts).max() > MAX_CELL_CHARS:  # (in bytes) the row-by-row path counts characters
        return None
    numeric = [col[name] for name in _NUMERIC_COLUMNS]
    parsed = _numbers(buf, block, starts[:, numeric].ravel(), seps[:, numeric].ravel())
    if parsed is None:
        return None
    values, empty = (a.reshape(n, len(numeric)) for a in parsed)
    return _checked_rows(values, empty, col, extra_cols,
                         lambda j: _texts(buf, block, starts[:, j], seps[:, j]))



def _checked_rows(values: np.ndarray, empty: np.ndarray, col: dict[str, int], extra_cols: dict[str, int],
                  text_column):
    """The fast paths' shared checks and assembly of ``(n, numeric columns)`` values.

    ``text_column(j)`` gives column ``j``'s stripped texts. None: something is
    off, and the caller falls back to the row-by-row parser that names it.
    """
    n = len(values)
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
    labels = {name: text_column(col[name]) for name in ("subject", "role", "session")}
    role = np.char.lower(labels["role"])
    if (labels["subject"] == "").any() or not np.isin(role, ROLES).all():
        return None
    missing = np.isnan(kp[..., 0]) | (score == 0.0)
    kps = np.concatenate([kp[..., :2], score[..., None]], axis=-1)
    kps[missing] = (np.nan, np.nan, 0.0)
    extra = {name: text_column(j) for name, j in extra_cols.items()}
    return (kps, labels["subject"], role, labels["session"], frame.astype(np.int64), width, height, extra)

class _Accumulator:
    """Parsed rows gathered into arrays sized from the file (no second copy at the end)."""

    _NUMBERS = {"kps": ((NUM_KEYPOINTS, 3), float), "frame": ((), np.int64), "width": ((), float),
                "height": ((), float)}

    def __init__(self, file_size: int, extra_names: list[str]):
        self.file_size = file_size
        self.n = self.capacity = 0
        self.numbers: dict[str, np.ndarray] = {}
        self.texts: dict[str, list[np.ndarray]] = {k: [] for k in ("subject", "role", "session")}
        self.extra: dict[str, list[np.ndarray]] = {k: [] for k in extra_names}

    def add(self, parsed, position: int | None) -> None:
        """Append parsed rows; ``position``: bytes of the file read so far (None: unknown)."""
        if parsed is None:
            return
        kps, subject, role, session, frame, width, height, extra = parsed
        stop = self.n + len(kps)
        if stop > self.capacity:  # the rows still to come, from the bytes per row so far
            estimate = int(stop * self.file_size / position * 1.05) + 64 if position else 0
            self._grow(max(estimate, stop, int(self.capacity * 1.25)))
        for name, value in (("kps", kps), ("frame", frame), ("width", width), ("height", height)):
            self.numbers[name][self.n:stop] = value
        for name, value in (("subject", subject), ("role", role), ("session", session)):
            self.texts[name].append(value)
        for name, value in extra.items():
            self.extra[name].append(value)
        self.n = stop

    def _grow(self, capacity: int) -> None:
        for name, (shape, dtype) in self._NUMBERS.items():
            new = np.empty((capacity, *shape), dtype=dtype)
            if name in self.numbers:
                new[:self.n] = self.numbers[name][:self.n]
            self.numbers[name] = new
        self.capacity = capacity

    def result(self):
        """``(kps, subject, role, session, frame, width, height, extra)`` of every row added."""
        if not self.capacity:
            self._grow(0)
        tight = self.capacity <= 1.2 * self.n + 64
        nums = {k: v[:self.n] if tight else v[:self.n].copy() for k, v in self.numbers.items()}

        def joined(parts):
            return np.concatenate(parts) if parts else np.zeros(0, dtype=str)

        return (nums["kps"], *(joined(self.texts[k]) for k in ("subject", "role", "session")),
                nums["frame"], nums["width"], nums["height"],
                {k: joined(v) for k, v in self.extra.items()})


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
    return _checked_rows(values, empty, col, extra_cols,
                         lambda j: np.char.strip(np.array([r[j] for r in body], dtype=str)))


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
