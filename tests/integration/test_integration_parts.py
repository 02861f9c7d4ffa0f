"""The parts that join perception and the simulator to the mission: the model
adapters, the subjects file, the simulated divers."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from drivers.sim.camera import SimCamera, SimPoseBackend
from drivers.sim.world import Diver, World
from mission.integration.models import (ModelSetIdentity, OnlineTrainer, load_model_set, load_subjects, main as models_main,
                                        subjects_from_dataset, write_subjects)
from mission.integration.world import body_of, build_world, draw_people
from mission.spec import load_mission
from perception.errors import InputError
from perception.features import adr
from perception.filtering import PoseFilter
from perception.synth import SynthConfig, generate

import integration_helpers as _helpers
MODELS = _helpers.MODELS


def filtered_adrs(subject: int, seed: int, count: int, t0: float = 0.0) -> np.ndarray:
    """ADRs of ``count`` filtered poses of one ANSUR person seen from 2 m in front."""
    models = load_model_set(MODELS)
    world = World([Diver("x", body_of(subject, "test"), (0.0, 0.0, 2.5), math.pi)], seed=seed)
    camera, backend = SimCamera(world, rate_hz=10), SimPoseBackend(seed=seed)
    pose_filter = PoseFilter(models.params.filter)
    poses, t = [], t0
    while len(poses) < count:
        for d in backend.detect(camera.capture(t, (-2.2, 0.0, 2.5, 0.0))):
            if d.keypoints is not None:
                poses.append(d.keypoints)
        t += 0.1
        kept = np.stack(poses)[pose_filter.mask(np.stack(poses))]
        poses = list(kept)
    return adr(np.stack(poses[:count]))


def test_pretrained_models_identify_the_people_they_were_trained_on():
    subjects = load_subjects(MODELS)
    models = ModelSetIdentity(load_model_set(MODELS), "All_NN_SVM", 0.5)
    assert sorted(models.labels) == sorted(subjects)
    frames, most = models.identifier.params.frames, models.identifier.params.max_frames
    for label in ("diver_2", "diver_4"):
        adrs = filtered_adrs(subjects[label]["ansur_subject_id"], 1, most)
        # as DATA_COLLECTION does: F frames, then F more while the decision is too close to call
        for n in range(frames, most + 1, frames):
            result = models.identify(adrs[:n])
            if result.decisive:
                break
        assert result.decisive and result.label == label and result.confidence >= 0.5
        assert set(result.probabilities) == set(subjects)
        assert sum(result.probabilities.values()) == pytest.approx(1.0)
    assert models.identify(np.empty((0, 45))).label is None


@pytest.mark.parametrize("name", ["All_NN_SVM", "All_NN", "Diver_KNN"])
def test_streaming_evidence_decides_like_the_whole_batch_with_the_models_chosen_method(name):
    subjects = load_subjects(MODELS)
    model_set = load_model_set(MODELS)
    models = ModelSetIdentity(model_set, name, 0.5)
    # the mission decides with the method chosen at training (recorded in the models directory)
    assert model_set[name].method is not None and models.identifier.method == model_set[name].method
    adrs = filtered_adrs(subjects["diver_3"]["ansur_subject_id"], 2, 50)
    evidence = models.evidence()
    assert evidence.identify().label is None  # nothing collected yet
    for start in range(0, 50, 7):  # batches as DATA_COLLECTION receives them
        evidence.add(adrs[start:start + 7])
    assert len(evidence) == 50
    streamed, batch = evidence.identify(), models.identify(adrs)
    assert streamed.label == batch.label == "diver_3"
    # float32 inference in other block sizes: equal up to rounding
    assert streamed.confidence == pytest.approx(batch.confidence, abs=1e-5)
    assert streamed.probabilities == pytest.approx(batch.probabilities, abs=1e-5)


def test_strangers_in_the_water_are_nobody_the_models_know():
    """Open set in the simulated water: ANSUR people the models never saw lie
    farther from every known diver than the divers the models were trained on.

    Golden test: it pins the shipped models' figures (seed 0). At 50 frames
    the known divers lie at 0.62-0.72 cross-session radii, all named, and
    the five strangers at 1.18-3.6, all rejected; the nearest stranger, at
    1.18, is still in the sequential decision's 0.8-1.2 band and is decided
    "nobody known" at 100 frames (1.22), as the mission's DATA_COLLECTION
    does by collecting on."""
    subjects = load_subjects(MODELS)
    divers = [subjects[f"diver_{i}"]["ansur_subject_id"] for i in range(1, 5)]
    strangers = draw_people(5, np.random.default_rng(5), {s["ansur_subject_id"] for s in subjects.values()})
    labels = ["diver_1", "diver_2", "diver_3", "diver_4"]
    for name in ("Diver_SVM", "Diver_NN_SVM"):
        models = ModelSetIdentity(load_model_set(MODELS), name, 0.5)
        assert models.identifier.params.reject_novelty == 1.0  # the model set's own parameter
        known = [models.identify(filtered_adrs(p, 3, 50)) for p in divers]
        unknown = [models.identify(filtered_adrs(p, 3, 50)) for p in strangers]
        assert all(r.label in (None, want) for r, want in zip(known, labels))  # never another diver's name
        assert sum(r.label is None for r in known) <= 1
        assert max(r.novelty for r in known) < 0.85
        assert min(r.novelty for r in unknown) > 1.0 and all(r.label is None for r in unknown)
        longer = [models.identify(filtered_adrs(p, 3, 100)) for p in divers]
        assert [r.label for r in longer] == labels
        strangers_longer = [models.identify(filtered_adrs(p, 3, 100)) for p in strangers]
        assert all(r.label is None and r.decisive for r in strangers_longer)
    lenient = ModelSetIdentity(load_model_set(MODELS), "Diver_SVM", 0.5, reject_novelty=None)
    assert lenient.identifier.params.reject_novelty is None
    assert lenient.identify(filtered_adrs(strangers[0], 3, 50)).novelty is None


def test_online_trainer_learns_the_divers_met_on_the_pretrained_embedding():
    people = draw_people(3, np.random.default_rng(0), set())
    trainer = OnlineTrainer(load_model_set(MODELS), "All_NN_SVM", 0.5, seed=0)
    names = ["diver_A", "diver_B", "diver_C"]
    models = trainer.train_online({n: filtered_adrs(p, 10, 50) for n, p in zip(names, people)})
    assert models.labels == names and models.name == "All_NN_SVM"
    pretrained = load_model_set(MODELS)
    assert models.model_set.embeddings["All"] is pretrained.embeddings["All"]
    for name, person in zip(names, people):
        assert models.identify(filtered_adrs(person, 20, 50, t0=30.0)).label == name


def test_subjects_file_round_trip_and_errors(tmp_path):
    train, _ = generate(SynthConfig(n_divers=2, n_swimmers=1, train_frames=3, test_frames=1,
                                    seed=4))
    from perception.datasets import write_keypoint_csv
    csv = tmp_path / "train.csv"
    write_keypoint_csv(csv, train)
    path = write_subjects(csv, tmp_path / "m")
    subjects = load_subjects(tmp_path / "m")
    assert path == tmp_path / "m" / "subjects.json"
    assert subjects == subjects_from_dataset(train)
    assert list(subjects) == ["diver_1", "diver_2", "swimmer_1"]
    assert subjects["swimmer_1"]["role"] == "swimmer"
    ids = dict(zip(train.subject, train.extra["ansur_subject_id"]))
    assert {k: v["ansur_subject_id"] for k, v in subjects.items()} == \
        {k: int(v) for k, v in ids.items()}
    with pytest.raises(InputError, match="is missing"):
        load_subjects(tmp_path)
    path.write_text(json.dumps({"format": "other"}))
    with pytest.raises(InputError, match="is not a diverid-subjects file"):
        load_subjects(tmp_path / "m")
    bare = dataclasses.replace(train, extra={})
    with pytest.raises(InputError, match="has no ansur_subject_id column"):
        subjects_from_dataset(bare)


def test_subjects_command(tmp_path, capsys):
    train, _ = generate(SynthConfig(n_divers=2, n_swimmers=0, train_frames=2, test_frames=1))
    from perception.datasets import write_keypoint_csv
    write_keypoint_csv(tmp_path / "t.csv", train)
    assert models_main(["subjects", str(tmp_path / "t.csv"), str(tmp_path / "m")]) == 0
    assert "2 subjects: diver_1=" in capsys.readouterr().out
    assert models_main(["subjects", str(tmp_path / "none.csv"), str(tmp_path / "m")]) == 2
    assert "none.csv" in capsys.readouterr().err


def test_the_shipped_subjects_are_the_synthetic_set_of_the_default_config():
    from perception.synth import choose_subjects
    people = {s.label: s.body.subject_id for s in choose_subjects(SynthConfig())}
    assert {k: v["ansur_subject_id"] for k, v in load_subjects(MODELS).items()} == people


def test_world_bodies_come_from_the_models_or_from_strangers():
    spec = load_mission(_helpers.OFFLINE)
    world, subjects = build_world(spec)
    known = load_subjects(MODELS)
    assert [d.label for d in world.divers] == ["diver_1", "diver_2", "diver_3"]
    for d in world.divers:
        assert d.subject_id == subjects[d.label] == known[d.label]["ansur_subject_id"]
    spec = load_mission(_helpers.ONLINE, ["simulator.divers=[a, b]"])
    world, subjects = build_world(spec)
    assert [d.label for d in world.divers] == ["a", "b"]
    assert not set(subjects.values()) & {e["ansur_subject_id"] for e in known.values()}
    again, _ = build_world(spec)
    assert [d.position for d in again.divers] == [d.position for d in world.divers]


def test_placed_divers_stand_where_the_file_says_facing_the_start():
    spec = load_mission(_helpers.OFFLINE, [
        "world.divers=[{label: diver_4, bearing_deg: 90, distance: 5, depth: 0.5}, "
        "{label: twin, bearing_deg: 180, distance: 3, appears_as: diver_4}, "
        "{label: guest, bearing_deg: 270, distance: 4, subject: 10385}]"])
    world, subjects = build_world(spec)
    a, twin, guest = world.divers
    assert a.position == pytest.approx((0.0, 5.0, 3.0)) and a.heading == pytest.approx(-math.pi / 2)
    assert twin.position == pytest.approx((-3.0, 0.0, 2.5))
    diver_4 = load_subjects(MODELS)["diver_4"]["ansur_subject_id"]
    assert subjects == {"diver_4": diver_4, "twin": diver_4, "guest": 10385}  # a look-alike
    assert guest.body.subject_id == 10385


def test_the_simulator_section_sets_whether_divers_face_the_vehicle():
    spec = load_mission(_helpers.OFFLINE, [
        "simulator.motion=still", "simulator.turn_rate_deg=30", "simulator.attention_range=5"])
    world, _ = build_world(spec)
    motion = world.motion
    assert motion.face_vehicle and motion.heading_wander_rad == 0.0
    assert motion.turn_rate_rad == pytest.approx(math.radians(30.0))
    assert motion.attention_range_m == 5.0
    off, _ = build_world(load_mission(_helpers.OFFLINE, ["simulator.face_vehicle=false"]))
    assert not off.motion.face_vehicle and off.motion.heading_wander_rad > 0


def test_the_missions_filter_thresholds_reach_the_pose_filter_in_the_water():
    from mission.wiring import build_parts

    default = load_mission(_helpers.OFFLINE)
    assert (default.perception.filter.hw_min, default.perception.filter.k_th,
            default.perception.filter.sw_min) == (10.0, 10.0, 10.0)
    spec = load_mission(_helpers.OFFLINE, ["perception.filter.hw_min=14", "perception.filter.sw_min=12"])
    parts = build_parts(spec)
    try:
        params = parts.perception.pose_filter.params
        trained = load_model_set(spec.models_path).params.filter
        assert (params.hw_min, params.k_th, params.sw_min) == (14.0, 10.0, 12.0)
        assert params.similar_tolerance == trained.similar_tolerance  # tolerances as trained
    finally:
        parts.close()
