"""The keypoint dataset CSV format: round trips and every kind of bad input."""

import csv

import numpy as np
import pytest

from perception.datasets import (HEADER, KEYPOINT_COLUMNS, KeypointDataset, _parse_rows_checked,
                                 read_keypoint_csv, write_keypoint_csv)
from perception.errors import InputError


def make_dataset(n=6, subjects=("alice", "bob"), seed=0):
    rng = np.random.default_rng(seed)
    kps = np.concatenate([rng.uniform(0, 1000, (n, 17, 2)), rng.uniform(0.1, 1, (n, 17, 1))], -1)
    kps[0, 3] = (np.nan, np.nan, 0.0)
    kps[1, 16] = (np.nan, np.nan, 0.0)
    subject = np.array([subjects[i % len(subjects)] for i in range(n)])
    role = np.where(np.arange(n) % 2 == 0, "diver", "swimmer")
    return KeypointDataset(kps, subject, role, np.full(n, "s1"), np.arange(n), np.full(n, 1280.0),
                           np.full(n, 720.0))


def rows_of(data: KeypointDataset, path):
    write_keypoint_csv(path, data)
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def write_rows(path, rows):
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return path


def test_round_trip_keeps_everything_to_a_thousandth(tmp_path):
    data = make_dataset()
    path = tmp_path / "d.csv"
    write_keypoint_csv(path, data)
    back = read_keypoint_csv(path, min_subjects=2)
    assert np.allclose(back.keypoints, data.keypoints, atol=5e-4, equal_nan=True)
    assert np.isnan(back.keypoints[0, 3, :2]).all() and back.keypoints[0, 3, 2] == 0
    for name in ("subject", "role", "session", "frame", "width", "height"):
        assert (getattr(back, name) == getattr(data, name)).all(), name
    assert back.source == str(path)
    header = path.read_text().splitlines()[0].split(",")
    assert tuple(header) == HEADER


def test_round_trip_of_extra_columns_and_awkward_labels(tmp_path):
    data = make_dataset(subjects=('diver "A", left', "nancy"))
    data.extra = {"ansur_subject_id": np.arange(len(data)) + 10000}
    data = KeypointDataset(data.keypoints, data.subject, data.role, data.session, data.frame,
                           data.width, data.height, extra=data.extra)
    path = tmp_path / "d.csv"
    write_keypoint_csv(path, data)
    back = read_keypoint_csv(path, min_subjects=2)
    assert back.subjects == ['diver "A", left', "nancy"]  # quoting, and 'nan' inside a label survives
    assert back.extra["ansur_subject_id"].tolist() == [str(10000 + i) for i in range(len(data))]
    assert len(back.select(back.subject == "nancy").extra["ansur_subject_id"]) == 3
    both = KeypointDataset.concatenate([back, back])
    assert len(both.extra["ansur_subject_id"]) == 2 * len(data)


def test_append_adds_rows_and_refuses_foreign_files(tmp_path):
    path = tmp_path / "d.csv"
    write_keypoint_csv(path, make_dataset(4), append=True)  # creates
    write_keypoint_csv(path, make_dataset(4, seed=1), append=True)
    assert len(read_keypoint_csv(path)) == 8
    other = tmp_path / "other.csv"
    other.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(InputError, match="cannot append") as err:
        write_keypoint_csv(other, make_dataset(2), append=True)
    assert str(other) in str(err.value)
    extra = make_dataset(2)
    extra.extra = {"note": np.array(["x", "y"])}
    with pytest.raises(InputError, match="extra columns"):
        write_keypoint_csv(path, extra, append=True)


def test_fast_and_row_by_row_readers_agree(tmp_path):
    data = make_dataset(20, subjects=("a", "b", "c"))
    path = tmp_path / "d.csv"
    rows = rows_of(data, path)
    fast = read_keypoint_csv(path)
    col = {name: rows[0].index(name) for name in HEADER}
    checked = _parse_rows_checked(rows[1:], col, {}, list(range(2, len(rows) + 1)), str(path))
    assert np.array_equal(fast.keypoints, checked[0], equal_nan=True)
    for got, expected in zip((fast.subject, fast.role, fast.session, fast.frame, fast.width,
                              fast.height), checked[1:7]):
        assert (got == expected).all()


def test_missing_file_directory_and_empty_files(tmp_path):
    with pytest.raises(InputError, match="no such file") as err:
        read_keypoint_csv(tmp_path / "nope.csv")
    assert "nope.csv" in str(err.value)
    with pytest.raises(InputError, match="is a directory"):
        read_keypoint_csv(tmp_path)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(InputError, match="empty file") as err:
        read_keypoint_csv(empty)
    assert str(empty) in str(err.value)
    header_only = tmp_path / "header.csv"
    header_only.write_text(",".join(HEADER) + "\n\n")
    with pytest.raises(InputError, match="no data rows"):
        read_keypoint_csv(header_only)
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError, match="UTF-8"):
        read_keypoint_csv(binary)


def test_missing_columns_are_named(tmp_path):
    rows = rows_of(make_dataset(), tmp_path / "d.csv")
    drop = [rows[0].index("role"), rows[0].index("left_knee_y")]
    cut = [[c for j, c in enumerate(r) if j not in drop] for r in rows]
    path = write_rows(tmp_path / "cut.csv", cut)
    with pytest.raises(InputError) as err:
        read_keypoint_csv(path)
    message = str(err.value)
    assert f"{path}:1" in message and "'role'" not in message  # names, not reprs
    assert "role" in message and "left_knee_y" in message


@pytest.mark.parametrize("column, value, expected", [
    ("left_hip_x", "abc", "expected a number"),
    ("frame", "", "expected a number"),
    ("frame", "1.5", "expected an integer"),
    ("frame", "1e300", "expected an integer below"),
    ("nose_y", "nan", "expected a finite number"),
    ("right_wrist_x", "inf", "expected a finite number"),
    ("left_ankle_score", "-inf", "expected a finite number"),
    ("width", "-1280", "expected a positive image size"),
    ("height", "0", "expected a positive image size"),
    ("height", "NaN", "expected a finite number"),
    ("left_eye_score", "1.5", "expected a score in [0, 1]"),
    ("role", "pilot", "expected 'diver' or 'swimmer'"),
    ("subject", "  ", "expected a subject label"),
    ("left_elbow_y", "", "only one of x/y"),
])
def test_each_bad_value_names_file_row_and_field(tmp_path, column, value, expected):
    rows = rows_of(make_dataset(), tmp_path / "d.csv")
    bad_row = 4  # the 4th data row = line 5 of the file
    rows[bad_row][rows[0].index(column)] = value
    path = write_rows(tmp_path / "bad.csv", rows)
    with pytest.raises(InputError) as err:
        read_keypoint_csv(path)
    message = str(err.value)
    assert message.startswith(f"{path}:{bad_row + 1}:"), message
    assert expected in message
    field = column.rsplit("_", 1)[0] if expected == "only one of x/y" else column
    assert field in message


def test_the_first_bad_row_is_reported(tmp_path):
    rows = rows_of(make_dataset(), tmp_path / "d.csv")
    rows[5][rows[0].index("left_hip_x")] = "x"
    rows[2][rows[0].index("nose_x")] = "inf"
    path = write_rows(tmp_path / "bad.csv", rows)
    with pytest.raises(InputError, match=r":3: column 'nose_x'"):
        read_keypoint_csv(path)


def test_too_few_subjects_is_an_error(tmp_path):
    path = tmp_path / "one.csv"
    write_keypoint_csv(path, make_dataset(subjects=("solo",)))
    assert read_keypoint_csv(path).subjects == ["solo"]
    with pytest.raises(InputError, match=r"1 subject\(s\) \['solo'\].*at least 2") as err:
        read_keypoint_csv(path, min_subjects=2)
    assert str(path) in str(err.value)


def test_short_rows_blank_lines_and_a_score_of_zero_mean_missing(tmp_path):
    rows = rows_of(make_dataset(), tmp_path / "d.csv")
    rows.insert(3, [])  # blank line is skipped
    rows[1][rows[0].index("nose_score")] = "0"  # zero score: missing even with x/y
    last = rows[0].index(KEYPOINT_COLUMNS[-1])
    rows[2] = rows[2][:last - 2]  # right_ankle cells cut off: missing
    path = write_rows(tmp_path / "odd.csv", rows)
    data = read_keypoint_csv(path)
    assert len(data) == 6
    assert np.isnan(data.keypoints[0, 0, :2]).all() and data.keypoints[0, 0, 2] == 0
    assert np.isnan(data.keypoints[1, 16, :2]).all()


def test_in_memory_dataset_checks_shapes():
    data = make_dataset()
    with pytest.raises(ValueError, match="subject"):
        KeypointDataset(data.keypoints, data.subject[:2], data.role, data.session, data.frame,
                        data.width, data.height)
    with pytest.raises(ValueError, match="clashes"):
        KeypointDataset(data.keypoints, data.subject, data.role, data.session, data.frame,
                        data.width, data.height, extra={"frame": data.frame})


def test_writing_no_rows_gives_a_header_only_file_that_appends(tmp_path):
    from perception.keypoints import empty_keypoints
    nothing = KeypointDataset(empty_keypoints(0), np.array([], str), np.array([], str),
                              np.array([], str), np.array([], int), np.array([]), np.array([]))
    path = tmp_path / "none.csv"
    write_keypoint_csv(path, nothing)
    assert path.read_text().splitlines() == [",".join(HEADER)]
    write_keypoint_csv(path, nothing, append=True)
    assert len(path.read_text().splitlines()) == 1
