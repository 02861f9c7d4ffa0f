"""Hostile datasets, parameters and models directories (issue 12): one InputError, never a
traceback or a hang — a test per class, and a seeded fuzz test over damaged files."""

from __future__ import annotations

import dataclasses
import io
import json
import os
import random
import shutil
import zipfile

import numpy as np
import pytest

import perception.datasets as datasets
import perception.models as models_module
from perception.classifiers import ADRClassifier, make_head
from perception.cli import main
from perception.datasets import HEADER, read_keypoint_csv, write_keypoint_csv
from perception.embedding import EmbeddingModel
from perception.errors import InputError
from perception.models import MANIFEST, ModelSet, write_hashes
from perception.novelty import WindowNovelty
from perception.params import IdentifyParams, InvalidParameter, PaperParams, TrainingSchedule, override
from perception.training import extract_features

import learning_fakes as fakes

TINY = dataclasses.replace(fakes.TINY_PARAMS, classifier=dataclasses.replace(
    fakes.TINY_PARAMS.classifier, classifier_epochs=2))


# ------------------------------------------------------------------------------ datasets

@pytest.fixture(scope="module")
def csv_text(tmp_path_factory):
    path = tmp_path_factory.mktemp("csv") / "d.csv"
    train, _ = fakes.same_split(seed=3, n_per_train=12, n_per_test=1)
    write_keypoint_csv(path, train)
    return path.read_text()


def write(tmp_path, text, name="bad.csv"):
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8") if isinstance(text, str) else text)
    return path


def error_of(path) -> str:
    with pytest.raises(InputError) as err:
        read_keypoint_csv(path)
    return str(err.value)


def test_an_unterminated_quote_names_its_row(tmp_path, csv_text):
    lines = csv_text.splitlines(keepends=True)
    lines[4] = lines[4].replace(",D", ',"D', 1)
    message = error_of(write(tmp_path, "".join(lines)))
    assert message.startswith(f"{tmp_path / 'bad.csv'}:5: ") and "never closed" in message
    big = write(tmp_path, "".join(lines[:5]) + "".join(lines[5:]) * 300, "big.csv")  # runs past the cell limit
    assert error_of(big).startswith(f"{big}:5: a cell longer than")


def test_a_200000_character_cell_is_refused_by_name(tmp_path, csv_text):
    lines = csv_text.splitlines(keepends=True)
    lines[3] = lines[3].replace(",D", "," + "D" * 200_000, 1)
    message = error_of(write(tmp_path, "".join(lines)))
    assert message == (f"{tmp_path / 'bad.csv'}:4: column 'subject' has a cell of 200001 characters "
                       f"(expected at most {datasets.MAX_CELL_CHARS})")


def test_a_fifo_or_device_is_refused_without_opening_it(tmp_path):
    fifo = tmp_path / "data.csv"
    os.mkfifo(fifo)  # opening it for reading would block until a writer came
    assert "is a FIFO, not a regular file" in error_of(fifo)
    assert "not a regular file" in error_of("/dev/zero")
    with pytest.raises(InputError, match="FIFO"):
        write_keypoint_csv(fifo, fakes.dataset(1, 1, 3), append=True)


def test_a_utf8_byte_order_mark_is_accepted(tmp_path, csv_text):
    plain = read_keypoint_csv(write(tmp_path, csv_text, "plain.csv"))
    bom = read_keypoint_csv(write(tmp_path, "\ufeff" + csv_text.replace("\n", "\r\n"), "bom.csv"))
    assert np.array_equal(plain.keypoints, bom.keypoints, equal_nan=True)
    assert (plain.subject == bom.subject).all() and len(bom) == 60


def test_malformed_quoting_nul_bytes_and_non_utf8_name_their_row(tmp_path, csv_text):
    lines = csv_text.splitlines(keepends=True)
    for row, bad, expected in [(3, '"D"x', "not valid CSV"), (6, "D\x00", "NUL byte"),
                               (7, "D\udcff", "not a UTF-8 text file")]:
        copy = list(lines)
        copy[row - 1] = copy[row - 1].replace(",D", "," + bad, 1)
        data = "".join(copy).encode("utf-8", "surrogateescape")
        message = error_of(write(tmp_path, data))
        assert message.startswith(f"{tmp_path / 'bad.csv'}:{row}: ") and expected in message, message


def test_the_block_reader_matches_python_float_and_keeps_row_numbers(tmp_path, monkeypatch):
    """Exact parsing of plain decimals; errors in later blocks and after quoted cells keep their row."""
    rng = np.random.default_rng(0)
    n = 400
    data = fakes.dataset(2, 1, n // 3 + 1)
    data = data.select(np.arange(n))
    texts = [f"{v:.{rng.integers(0, 9)}f}" for v in rng.uniform(-2e3, 2e3, n)]
    path = tmp_path / "d.csv"
    write_keypoint_csv(path, data)
    rows = path.read_text().splitlines()
    col = HEADER.index("left_shoulder_x")
    for i, text in enumerate(texts):
        cells = rows[i + 1].split(",")
        cells[col] = text
        rows[i + 1] = ",".join(cells)
    rows[200] = rows[200].replace(",S0,", ',"S0",', 1)  # the csv-module path from here on
    path.write_text("\n".join(rows) + "\n")
    monkeypatch.setattr(datasets, "BLOCK_BYTES", 4096)  # many blocks
    back = read_keypoint_csv(path)
    assert back.keypoints[:, 5, 0].tolist() == [float(t) for t in texts]  # bit-identical to float()
    for bad_row in (57, 333):  # before and after the switch to the csv module
        broken = list(rows)
        broken[bad_row - 1] = broken[bad_row - 1].replace(",diver,", ",pilot,").replace(",swimmer,", ",pilot,")
        path.write_text("\n".join(broken) + "\n")
        assert error_of(path).startswith(f"{path}:{bad_row}: column 'role' is 'pilot'")


@pytest.mark.parametrize("assignment, expected", [
    ("identify.frames=0", "expected an integer from 1 to 100000 (the default is 50)"),
    ("classifier.knn_k=0", "expected an integer from 1 to 1000000"),
    ("embedding.output_dim=0", "expected an integer from 1 to 16384"),
    ("classifier.svm_gamma=banana", "expected 'scale', 'auto' or a number > 0"),
    ("identify.method=bogus", "expected one of 'auto', 'vote', 'mean_proba', 'aggregate', 'likelihood', 'window'"),
    ("filter.upper_to_lower_arm_min=2", "upper_to_lower_arm_min <= upper_to_lower_arm_max"),
    ("embedding.hidden_dims=", "1 to 16 layer widths"),
])
def test_out_of_range_params_are_refused_at_the_assignment(assignment, expected):
    with pytest.raises(InputError) as err:
        override(PaperParams(), [assignment])
    assert str(err.value).startswith(f"--param {assignment}: found ")
    assert expected in str(err.value)


def test_params_are_checked_whoever_builds_them():
    with pytest.raises(InvalidParameter, match=r"identify.frames is 0 \(expected an integer"):
        IdentifyParams(frames=0)
    with pytest.raises(InvalidParameter, match="schedule.optimizer"):
        TrainingSchedule(optimizer="rmsprop")
    assert PaperParams() == PaperParams()  # the defaults pass their own checks


def test_train_refuses_a_bad_param_before_reading_data(tmp_path, capsys):
    code = main(["train", "--data", str(tmp_path / "none.csv"), "--out", str(tmp_path / "m"),
                 "--param", "classifier.knn_k=0"])
    assert code == 2 and "--param classifier.knn_k=0" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


# ------------------------------------------------------------------------------ models

@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A small models directory (three models, one embedding) and a test CSV of its people."""
    root = tmp_path_factory.mktemp("small")
    train, test = fakes.same_split(seed=5, n_per_train=30, n_per_test=60, noise=0.004)
    feats = extract_features(train, TINY)
    emb = EmbeddingModel(TINY.embedding, TrainingSchedule(epochs=1, patience=0, validation_fraction=0.0)).fit(
        feats.adrs, feats.subject)
    heads = {}
    for name, kind, embedding in (("All_KNN", "knn", None), ("All_SVM", "svm", None), ("All_NN", "net", emb)):
        heads[name] = ADRClassifier(make_head(kind, TINY.classifier), embedding, name, WindowNovelty(frames=10),
                                    make_head(kind, TINY.classifier), window_frames=10, window_samples=20
                                    ).fit(feats.adrs, feats.subject, feats.session)
    ModelSet({"All": emb}, heads, TINY, {}).save(root / "models")
    write_keypoint_csv(root / "test.csv", test)
    return root


@pytest.fixture
def copy(small, tmp_path):
    shutil.copytree(small / "models", tmp_path / "m")
    return tmp_path / "m"


def arrays_of(path):
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def rewrite(directory, file, change, rehash=True):
    """Change the arrays of one file (and record its new hash: the checks behind the hash)."""
    arrays = arrays_of(directory / file)
    change(arrays)
    np.savez_compressed(directory / file, **arrays)
    if rehash:
        manifest = json.loads((directory / MANIFEST).read_text())
        for entry in list(manifest["models"].values()) + list(manifest["embeddings"].values()):
            if entry["file"] == file:
                entry["sha256"] = models_module.hashlib.sha256((directory / file).read_bytes()).hexdigest()
        (directory / MANIFEST).write_text(json.dumps(manifest))


def edit(directory, change):
    path = directory / MANIFEST
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest))


def load_error(directory) -> str:
    with pytest.raises(InputError) as err:
        ModelSet.load(directory)
    return str(err.value)


def test_a_swapped_label_inside_a_file_is_caught_by_its_hash(copy):
    def swap(a):
        labels = a["labels"].copy()
        first, second = labels == 0, labels == 1
        labels[first], labels[second] = 1, 0
        a["labels"] = labels
    rewrite(copy, "All_KNN.npz", swap, rehash=False)
    message = load_error(copy)
    assert message.startswith(f"{copy / 'All_KNN.npz'}: its SHA-256 is ")
    assert "damaged or changed after training" in message


def test_a_manifest_without_hashes_says_how_to_recover(copy):
    edit(copy, lambda m: [e.pop("sha256") for e in [*m["models"].values(), *m["embeddings"].values()]])
    message = load_error(copy)
    assert "records no sha256" in message and "retrain with 'diverid train'" in message
    assert f"python -m perception.models hash {copy}" in message
    write_hashes(copy)
    assert ModelSet.load(copy).names == ("All_KNN", "All_SVM", "All_NN")


@pytest.mark.parametrize("file, change, expected", [
    ("All_KNN.npz", lambda a: a.update(X=a["X"].astype(np.int64)), "array 'X' holds int64 (expected float32 or float64"),
    ("All_NN.npz", lambda a: a.update(W1=a["W1"] * 1j), "holds complex128"),
    ("All_SVM.npz", lambda a: a.update(gamma=np.array(1e308)), "array 'gamma' holds 1e+308"),
    ("All_SVM.npz", lambda a: a.update(gamma=np.array(1e9)), "RBF gamma 1e+09"),
    ("All_SVM.npz", lambda a: a.update(C=np.array("1.0")), "array 'C' holds <U3"),
    ("All_KNN.npz", lambda a: a.update(classes=a["classes"][::-1].copy()), "sorted order"),
    ("All_KNN.npz", lambda a: a.update(extra=np.zeros(3)), "unexpected array 'extra.npy'"),
    ("embedding_All.npz", lambda a: a.update(mean=a["mean"] * np.nan), "NaN or infinite"),
])
def test_damaged_arrays_behind_a_good_hash_are_refused(copy, file, change, expected):
    rewrite(copy, file, change)
    message = load_error(copy)
    assert message.startswith(f"{copy / file}: ") and expected in message, message


@pytest.mark.parametrize("change, expected", [
    (lambda m: m["params"]["embedding"].update(hidden_dims=5), "'params.embedding.hidden_dims' is 5"),
    (lambda m: m["params"]["filter"].update(hw_min="abc"), "'params.filter.hw_min' is 'abc' (expected a number >= 0)"),
    (lambda m: m["params"]["identify"].update(frames=0), "'params.identify.frames' is 0"),
    (lambda m: m["params"]["identify"].update(method="bogus"), "'params.identify.method' is 'bogus'"),
    (lambda m: m["models"]["All_KNN"].update(method="bogus"), "decision method 'bogus'"),
    (lambda m: m["models"]["All_NN"].update(embedding={"All": {"nested": [1]}}), "refers to embedding {'All'"),
    (lambda m: m["models"]["All_KNN"].update(head={"knn": 1}), "has head {'knn': 1}"),
    (lambda m: m.update(info={"embeddings": [1, 2]}), "'info.embeddings' is [1, 2]"),
    (lambda m: m["params"].update(schedule={}), "unknown section 'schedule'"),
])
def test_bad_manifests_name_the_field(copy, change, expected):
    edit(copy, change)
    message = load_error(copy)
    assert message.startswith(f"{copy / MANIFEST}: ") and expected in message, message


def test_a_deeply_nested_manifest_is_refused(copy):
    (copy / MANIFEST).write_text("[" * 100_000 + "]" * 100_000)
    assert "nested too deeply" in load_error(copy)


def test_a_small_file_declaring_a_huge_array_is_not_decompressed(copy, monkeypatch):
    """The header says 400 MB; the loader refuses it before reading any data."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays_of(copy / "All_KNN.npz").items():
            if name == "novelty_radius":
                continue
            member = io.BytesIO()
            np.lib.format.write_array(member, array)
            archive.writestr(name + ".npy", member.getvalue())
        header = io.BytesIO()
        np.lib.format.write_array_header_1_0(header, {"descr": "<f4", "fortran_order": False,
                                                      "shape": (100_000_000,)})
        with archive.open("novelty_radius.npy", "w", force_zip64=True) as fp:
            fp.write(header.getvalue())
            for _ in range(400):
                fp.write(bytes(1_000_000))  # 400 MB of zeros: compresses to ~0.4 MB
    (copy / "All_KNN.npz").write_bytes(buffer.getvalue())
    assert (copy / "All_KNN.npz").stat().st_size < 1_000_000
    read_array = np.lib.format.read_array

    def guarded(fp, *args, **kwargs):
        assert "novelty_radius" not in fp.name, "the huge array's data was read"
        return read_array(fp, *args, **kwargs)

    monkeypatch.setattr(np.lib.format, "read_array", guarded)
    message = load_error(copy)
    assert "array 'novelty_radius' is 400000" in message and "expected at most 268435456" in message


def test_evaluate_with_more_frames_than_any_subject_has_is_a_clear_error(small, capsys):
    code = main(["evaluate", "--models", str(small / "models"), "--data", str(small / "test.csv"),
                 "--frames", "100000"])
    err = capsys.readouterr().err
    assert code == 2 and "--frames: no window of 100000 frames for model All_KNN" in err and "nan" not in err
    with pytest.raises(SystemExit) as exit_:
        main(["evaluate", "--models", str(small / "models"), "--data", str(small / "test.csv"),
              "--frames", "1000000000"])
    assert exit_.value.code == 2 and "frame counts must be integers from 1 to 100000" in capsys.readouterr().err


# ------------------------------------------------------------------------------ fuzz

def _mutate_csv(text: str, rng: random.Random) -> bytes:
    data = bytearray(text.encode())
    kind = rng.randrange(9)
    if kind == 0:  # flip bytes
        for _ in range(rng.randint(1, 20)):
            data[rng.randrange(len(data))] = rng.randrange(256)
    elif kind == 1:  # truncate
        data = data[:rng.randrange(len(data))]
    elif kind == 2:  # a stray quote
        data.insert(rng.randrange(len(data)), ord('"'))
    elif kind == 3:  # drop separators
        for _ in range(rng.randint(1, 10)):
            at = data.find(b",", rng.randrange(len(data)))
            if at >= 0:
                del data[at]
    elif kind == 4:  # a long cell
        at = rng.randrange(len(data))
        data[at:at] = b"9" * rng.choice([5000, 200_000])
    elif kind == 5:  # odd bytes
        at = rng.randrange(len(data))
        data[at:at] = rng.choice([b"\x00", b"\xef\xbb\xbf", b"\r", b"\n\n", b"nan", b"1e999", b"\xff\xfe"])
    elif kind == 6:  # shuffle lines
        lines = bytes(data).split(b"\n")
        rng.shuffle(lines)
        data = bytearray(b"\n".join(lines))
    elif kind == 7:  # a header cell renamed
        data = bytearray(bytes(data).replace(rng.choice([b"frame", b"role", b"nose_x", b"subject"]), b"x", 1))
    else:  # a value replaced
        cells = bytes(data).split(b",")
        cells[rng.randrange(len(cells))] = rng.choice([b"", b"-1", b"abc", b"1.5", b"  ", b'"a,b"', b"2"])
        data = bytearray(b",".join(cells))
    return bytes(data)


def test_fuzzed_datasets_end_in_an_input_error_or_a_dataset(tmp_path, csv_text, monkeypatch):
    rng = random.Random(12)
    outcomes = {"ok": 0, "error": 0}
    for i in range(150):
        monkeypatch.setattr(datasets, "BLOCK_BYTES", rng.choice([4 << 20, 2048]))
        path = write(tmp_path, _mutate_csv(csv_text, rng), f"f{i}.csv")
        try:
            data = read_keypoint_csv(path)
        except InputError as exc:
            assert str(exc).startswith(str(path)), str(exc)
            assert "\n" not in str(exc)
            outcomes["error"] += 1
        else:
            assert data.keypoints.shape[1:] == (17, 3)
            outcomes["ok"] += 1
    assert outcomes["error"] > 75 and outcomes["ok"] > 5  # both kinds of outcome were exercised


_JUNK = [None, "x", 0, -1, 1e308, float("nan"), [], {}, [[[[1]]]], {"file": {"file": "x"}}, True, "../x.npz"]


def _set_random(node, rng):
    """Replace one random value somewhere inside a JSON tree."""
    while True:
        keys = list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []
        if not keys:
            return
        key = rng.choice(keys)
        if isinstance(node[key], (dict, list)) and node[key] and rng.random() < 0.7:
            node = node[key]
            continue
        node[key] = rng.choice(_JUNK)
        return


def test_fuzzed_models_directories_end_in_an_input_error(small, tmp_path):
    rng = random.Random(12)
    source = small / "models"
    loaded = 0
    for i in range(40):
        target = tmp_path / f"m{i}"
        shutil.copytree(source, target)
        files = sorted(p.name for p in target.glob("*.npz"))
        kind = i % 4
        if kind == 0:  # bytes of a model file flipped (no new hash)
            path = target / rng.choice(files)
            data = bytearray(path.read_bytes())
            for _ in range(rng.randint(1, 8)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            path.write_bytes(bytes(data))
        elif kind == 1:  # the manifest's JSON damaged
            text = (target / MANIFEST).read_text()
            cut = rng.randrange(len(text))
            (target / MANIFEST).write_text(text[:cut] + rng.choice(["", "}", '"', "[", "9" * 5000]) + text[cut + 1:])
        elif kind == 2:  # a value of the manifest replaced
            edit(target, lambda m: _set_random(m, rng))
        else:  # an array replaced behind a recorded hash
            def change(arrays):
                name = rng.choice(sorted(arrays))
                value = arrays[name]
                arrays[name] = rng.choice([
                    value.astype(np.int32) if value.dtype.kind == "f" else np.zeros(value.shape),
                    np.full(value.shape, rng.choice([np.nan, np.inf, 1e300])),
                    value.reshape(-1)[:max(1, value.size // 2)] if value.size else np.zeros(2),
                    np.array("text"), np.zeros((2, 2, 2)),
                ])
            rewrite(target, rng.choice(files), change)
        try:
            ModelSet.load(target)
        except InputError as exc:
            assert str(target) in str(exc), str(exc)
        else:
            loaded += 1
    assert loaded <= 10  # most damage must be refused; what loads was harmless (e.g. a summary field)
