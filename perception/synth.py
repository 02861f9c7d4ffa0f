"""Realistic synthetic keypoint datasets, a stand-in for the paper's private UDI set.

UDI (paper §IV) has 4 divers and 4 swimmers standing upright and facing the
camera, filmed at varying distances; training images came from a 720p GoPro,
the robot's camera is 1080p. :func:`generate` rebuilds that situation from
real bodies:

1. people drawn from ANSUR II (:mod:`perception.body`), their measurements
   mapped onto joint centres; divers wear gear;
2. per frame a natural standing posture, plus each person's own habits, which
   change between sessions (people stand differently on different days);
3. a pinhole camera (:mod:`perception.camera`) moving smoothly around the
   person within a session's distance band, height band and azimuth range,
   hand-held or robot-mounted (aim jitter, roll);
4. a pose estimator's noise and failures (:mod:`perception.observation`);
   keypoints outside the image are missing.

The defaults keep the task honest: training and test data come from
different sessions — another camera (720p vs 1080p), another distance band
(1–3.5 m in the training sessions vs 3–6 m), another camera height — so a
model must generalise across viewpoints, as on the robot. The training
footage is filmed on :data:`TRAIN_DAYS` days (three camera set-ups, each
twice), which lets training calibrate its decisions across sessions. Named
difficulty presets (:data:`PRESETS`: ``clean``, ``realistic``, ``harsh``) set
the pose estimator's noise: with ``clean`` a sensible anthropometric filter
rejects a noticeable share of the poses and single frames are often
misidentified, while a decision over 50 frames can be right; ``realistic``
brings per-frame accuracy to about one half, ``harsh`` lower still.

Frames are sampled from video about twice a second: posture is drawn afresh
per frame, the camera path is smooth (AR(1) with ``camera_smoothness``).
Everything is vectorised over all subjects and frames of a split.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from .body import Body, PostureParams, pose_keypoints, sample_habits, sample_pose_angles, \
    sample_subjects, stack_bodies
from .camera import aim_at, body_to_camera, camera_preset
from .datasets import KeypointDataset
from .errors import InputError
from .keypoints import KP
from .observation import ObservationModel, person_scale_px


@dataclass(frozen=True)
class SessionSpec:
    """How one split's recording session was filmed.

    Attributes:
        camera: a :data:`perception.camera.CAMERA_PRESETS` name.
        distance: ``(min, max)`` horizontal camera–person distance, metres.
        camera_height: ``(min, max)`` camera height above the ground, metres.
        azimuth_deg: largest angle of the camera around the person, left or
            right of straight in front (the person stays front-facing).
        aim_height: ``(min, max)`` height the camera points at, metres.
        aim_jitter_deg: SD of pointing errors (yaw and pitch), degrees.
        roll_sd_deg: SD of the camera's roll, degrees.
    """

    camera: str
    distance: tuple[float, float]
    camera_height: tuple[float, float]
    azimuth_deg: float = 20.0
    aim_height: tuple[float, float] = (0.8, 1.2)
    aim_jitter_deg: float = 3.0
    roll_sd_deg: float = 3.0

    def label(self, split: str) -> str:
        """Session label for the dataset's ``session`` column."""
        return f"{split}-{self.camera}-{self.distance[0]:g}-{self.distance[1]:g}m"

    def check(self, where: str) -> None:
        """Raise :class:`InputError` for an impossible session."""
        camera_preset(self.camera)
        for name in ("distance", "camera_height", "aim_height"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi):
                raise InputError(f"is {lo}..{hi} (expected 0 <= min <= max)", f"{where}.{name}")
        if self.distance[0] < 0.3:
            raise InputError(f"starts at {self.distance[0]} m (expected >= 0.3 m: the whole "
                             "upper body must fit in view)", f"{where}.distance")
        if not 0 <= self.azimuth_deg < 80:
            raise InputError(f"is {self.azimuth_deg} (expected 0..80 degrees)", f"{where}.azimuth_deg")


#: The GoPro set-ups of the training data: hand-held by a diver, close: near,
#: farther and filmed from lower down. :func:`training_sessions` films them on
#: several days (each session draws every person's habits afresh); several
#: sessions let ``diverid train`` calibrate its decisions and its open-set
#: radius across sessions (leave one out).
TRAIN_SETUPS: tuple[SessionSpec, ...] = (
    SessionSpec(camera="720p", distance=(1.0, 2.5), camera_height=(0.6, 1.6),
                azimuth_deg=20.0, aim_jitter_deg=3.0, roll_sd_deg=3.0),
    SessionSpec(camera="720p", distance=(2.0, 3.5), camera_height=(0.6, 1.6),
                azimuth_deg=20.0, aim_jitter_deg=3.0, roll_sd_deg=3.0),
    SessionSpec(camera="720p", distance=(1.5, 3.5), camera_height=(0.4, 1.0),
                azimuth_deg=25.0, aim_jitter_deg=3.0, roll_sd_deg=3.0),
)
TRAIN_DAYS = 6
"""Training sessions (days) :class:`SynthConfig` films by default, cycling
through :data:`TRAIN_SETUPS`. Six, not three: a person's centroid averages
six days of posture habits, so a known person met on a new day is decided
right more often (realistic, All_NN_SVM at F = 50, seeds 0–2: 93.8 → 96.6 %,
known windows rejected 7.6 → 1.4 %; README, "Six training days by default")."""


def training_sessions(count: int = TRAIN_DAYS) -> tuple[SessionSpec, ...]:
    """``count`` training sessions cycling through :data:`TRAIN_SETUPS`'
    three set-ups (near, farther, lower), each on its own day (fresh habits).

    More days of the same footage (the split's frames are shared among them)
    is what most helps a model meet a known person on a new day: see README,
    "Six training days by default".

    Raises:
        InputError: ``count`` < 1.
    """
    if int(count) < 1:
        raise InputError(f"is {count} (expected at least 1 training session)", "train_sessions")
    return tuple(TRAIN_SETUPS[i % len(TRAIN_SETUPS)] for i in range(int(count)))


#: The robot's camera: farther, lower and steadier (the dive is another session).
TEST_SESSION = SessionSpec(camera="1080p", distance=(3.0, 6.0), camera_height=(0.5, 1.2),
                           azimuth_deg=15.0, aim_jitter_deg=2.0, roll_sd_deg=1.0)


@dataclass(frozen=True)
class SynthPreset:
    """A named difficulty: the pose estimator's noise and failure rates.

    Sessions stay the same across presets (so their figures compare noise
    with noise); only the observation model changes. ``diverid synth
    --preset NAME`` and ``benchmarks/bench_perception.py`` use them.

    Attributes:
        name: the preset's name.
        noise_scale: :attr:`ObservationModel.noise_scale` (keypoint noise, in
            COCO OKS units).
        failure_scale: multiplies every failure rate of the default
            :class:`ObservationModel` (fast arms, swaps, misses, garbage).
        summary: what a user gets, measured (``diverid evaluate``, medians
            over seeds; README, "Difficulty presets").
    """

    name: str
    noise_scale: float
    failure_scale: float
    summary: str


PRESETS: dict[str, SynthPreset] = {p.name: p for p in (
    SynthPreset("clean", 0.1, 1.0, "a careful estimator on clear footage: per-frame accuracy about 0.8"),
    SynthPreset("realistic", 0.2, 1.0, "underwater footage: per-frame accuracy about 0.5, "
                                       "a third of the poses filtered out"),
    SynthPreset("harsh", 0.3, 1.0, "murky water, a weak estimator: per-frame accuracy about 0.35, "
                                   "two thirds of the poses filtered out"),
)}
"""The named difficulty presets, easiest first."""
DEFAULT_PRESET = "clean"


@dataclass(frozen=True)
class SynthConfig:
    """What :func:`generate` builds. Defaults: UDI's 8 people and its 1,600
    training frames per person (on :data:`TRAIN_DAYS` days), and 1,500 test frames per
    person in the robot's session — more than UDI's 400, so that F = 50
    decisions are measured on ~25 independent windows per person.

    Attributes:
        n_divers, n_swimmers: people per role (divers wear gear).
        train_frames, test_frames: frames per person in each split.
        seed: fixes everything; each split and the choice of people use their
            own random streams, so changing one split's size leaves the other
            split unchanged.
        train, test: the sessions of each split; a split's frames per person
            are shared out evenly among its sessions (the first sessions get
            the remainder).
        observation: the pose estimator's noise and failures.
        sex: draw only ``"male"`` or ``"female"`` people, or anyone (``None``).
        camera_smoothness: frame-to-frame correlation of the camera path.
        diver_posture, swimmer_posture: posture distributions per role.
    """

    n_divers: int = 4
    n_swimmers: int = 4
    train_frames: int = 1600
    test_frames: int = 1500
    seed: int = 0
    train: tuple[SessionSpec, ...] = training_sessions()
    test: tuple[SessionSpec, ...] = (TEST_SESSION,)
    observation: ObservationModel = field(default_factory=ObservationModel)
    sex: str | None = None
    camera_smoothness: float = 0.9
    diver_posture: PostureParams = field(default_factory=lambda: PostureParams.for_role("diver"))
    swimmer_posture: PostureParams = field(default_factory=lambda: PostureParams.for_role("swimmer"))

    def check(self) -> None:
        """Raise :class:`InputError` naming the first impossible setting."""
        for name in ("n_divers", "n_swimmers", "train_frames", "test_frames"):
            if int(getattr(self, name)) < 0:
                raise InputError(f"is {getattr(self, name)} (expected >= 0)", name)
        if self.n_divers + self.n_swimmers < 1:
            raise InputError("no subjects (expected at least one diver or swimmer)", "n_divers")
        if not 0 <= self.camera_smoothness < 1:
            raise InputError(f"is {self.camera_smoothness} (expected 0 <= x < 1)", "camera_smoothness")
        for split in ("train", "test"):
            sessions = getattr(self, split)
            if not sessions:
                raise InputError("has no session (expected at least one)", split)
            for i, session in enumerate(sessions):
                session.check(split if len(sessions) == 1 else f"{split}[{i}]")


@dataclass(frozen=True)
class Subject:
    """One synthetic participant."""

    label: str
    role: str
    body: Body


def choose_subjects(config: SynthConfig) -> list[Subject]:
    """The people of ``config``: ``diver_1..`` then ``swimmer_1..``, from ANSUR."""
    rng = np.random.default_rng(np.random.SeedSequence(config.seed).spawn(3)[0])
    n = config.n_divers + config.n_swimmers
    rows = sample_subjects(n, rng, config.sex)
    rows = rows[rng.permutation(n)]  # table order is men first; mix roles and sexes
    roles = ["diver"] * config.n_divers + ["swimmer"] * config.n_swimmers
    labels = [f"diver_{i + 1}" for i in range(config.n_divers)] + \
             [f"swimmer_{i + 1}" for i in range(config.n_swimmers)]
    return [Subject(label, role, Body.from_ansur(row)) for label, role, row in zip(labels, roles, rows)]


def _ar1(rng: np.random.Generator, shape: tuple[int, int], rho: float) -> np.ndarray:
    """``(S, T)`` standard-normal AR(1) paths with lag-1 correlation ``rho``
    along T (an exponential filter of white noise, applied by FFT)."""
    s_count, frames = shape
    if rho == 0 or frames < 2:
        return rng.standard_normal(shape)
    burn_in = int(np.ceil(np.log(1e-6) / np.log(rho)))  # kernel tail below 1e-6
    kernel = np.sqrt(1 - rho ** 2) * rho ** np.arange(burn_in + 1)
    noise = rng.standard_normal((s_count, frames + burn_in))
    size = frames + 2 * burn_in + 1
    path = np.fft.irfft(np.fft.rfft(noise, size) * np.fft.rfft(kernel, size), size)
    return path[:, burn_in:burn_in + frames]


def _smooth_uniform(rng, shape, rho: float, low, high) -> np.ndarray:
    """AR(1) paths mapped to (approximately) uniform marginals on ``[low, high]``
    through the logistic approximation of the normal CDF."""
    return low + (high - low) / (1.0 + np.exp(-1.702 * _ar1(rng, shape, rho)))


def _smooth_normal(rng, shape, rho: float, sd: float) -> np.ndarray:
    return sd * _ar1(rng, shape, rho)


def render_split(subjects: list[Subject], frames: int, session: SessionSpec, split: str,
                 config: SynthConfig, rng: np.random.Generator) -> KeypointDataset:
    """Film every subject for ``frames`` frames in ``session``: one split."""
    s_count, n = len(subjects), len(subjects) * frames
    who = np.repeat(np.arange(s_count), frames)
    roles = np.array([s.role for s in subjects])
    dims = stack_bodies([s.body for s in subjects], who)

    # Posture: per role distributions, per person-session habits, per frame draws.
    body_pts = np.empty((n, 17, 3))
    for role, posture in (("diver", config.diver_posture), ("swimmer", config.swimmer_posture)):
        rows = np.flatnonzero(roles[who] == role)
        if len(rows) == 0:
            continue
        habits = sample_habits(s_count, rng, posture)
        angles = sample_pose_angles(len(rows), rng, posture,
                                    {k: v[who[rows]] for k, v in habits.items()})
        body_pts[rows] = pose_keypoints({k: v[rows] for k, v in dims.items()}, angles,
                                        gear=np.full(len(rows), role == "diver"), posture=posture)

    # A smooth camera path per subject.
    rho, shape = config.camera_smoothness, (s_count, frames)
    ground = _smooth_uniform(rng, shape, rho, *session.distance).ravel()
    azimuth = np.deg2rad(_smooth_uniform(rng, shape, rho, -session.azimuth_deg,
                                         session.azimuth_deg)).ravel()
    height = _smooth_uniform(rng, shape, rho, *session.camera_height).ravel()
    aim = _smooth_uniform(rng, shape, rho, *session.aim_height).ravel()
    distance, lateral = ground * np.cos(azimuth), ground * np.sin(azimuth)
    pitch, yaw = aim_at(distance, lateral, height, aim)
    jitter = np.deg2rad(session.aim_jitter_deg)
    pitch = pitch + _smooth_normal(rng, shape, rho, jitter).ravel()
    yaw = yaw + _smooth_normal(rng, shape, rho, jitter).ravel()
    roll = _smooth_normal(rng, shape, rho, np.deg2rad(session.roll_sd_deg)).ravel()
    camera = camera_preset(session.camera)
    cam_pts = body_to_camera(body_pts, distance, lateral, height, pitch, yaw, roll)

    pixels = camera.project(cam_pts)
    pixels[~camera.in_image(pixels)] = np.nan
    pelvis_depth = cam_pts[:, [KP["left_hip"], KP["right_hip"]], 2].mean(1)
    scale = person_scale_px(dims["stature"], pelvis_depth, camera.fy)
    keypoints = config.observation.observe(pixels, scale, rng)

    labels = np.array([s.label for s in subjects])
    ansur_ids = np.array([s.body.subject_id for s in subjects])
    return KeypointDataset(
        keypoints, labels[who], roles[who], np.full(n, session.label(split)),
        np.tile(np.arange(frames), s_count), np.full(n, float(camera.width)),
        np.full(n, float(camera.height)), source=f"<synthetic {split}>",
        extra={"ansur_subject_id": ansur_ids[who]})


def generate(config: SynthConfig = SynthConfig()) -> tuple[KeypointDataset, KeypointDataset]:
    """Build the ``(train, test)`` datasets described by ``config``.

    Rows are subject-major within each session (all frames of ``diver_1``,
    then ``diver_2`` …), sessions in order; ``frame`` counts within a
    session; ``extra["ansur_subject_id"]`` names each row's ANSUR II person.
    A split of one session labels it ``{split}-{camera}-{band}``, of several
    ``{split}{i}-{camera}-{band}``.

    Raises:
        InputError: for an impossible configuration.
    """
    config.check()
    subjects = choose_subjects(config)
    _, train_seed, test_seed = np.random.SeedSequence(config.seed).spawn(3)
    return (_render_sessions(subjects, int(config.train_frames), config.train, "train", config, train_seed),
            _render_sessions(subjects, int(config.test_frames), config.test, "test", config, test_seed))


def _render_sessions(subjects, frames: int, sessions, split: str, config: SynthConfig,
                     seed: np.random.SeedSequence) -> KeypointDataset:
    if len(sessions) == 1:
        return render_split(subjects, frames, sessions[0], split, config, np.random.default_rng(seed))
    shares = [frames // len(sessions) + (i < frames % len(sessions)) for i in range(len(sessions))]
    parts = [render_split(subjects, n, session, f"{split}{i + 1}", config, np.random.default_rng(s))
             for i, (n, session, s) in enumerate(zip(shares, sessions, seed.spawn(len(sessions))))]
    return dataclasses.replace(KeypointDataset.concatenate(parts), source=f"<synthetic {split}>")


def preset_config(name: str = DEFAULT_PRESET, noise_scale: float | None = None,
                  failure_scale: float | None = None, **changes) -> SynthConfig:
    """The :class:`SynthConfig` of preset ``name`` (see :data:`PRESETS`), with ``changes``.

    ``noise_scale`` and ``failure_scale`` (see :func:`with_noise`, relative to
    the default :class:`ObservationModel`) replace the preset's own.

    Raises:
        InputError: an unknown preset name.
    """
    if name not in PRESETS:
        raise InputError(f"unknown preset {name!r} (expected one of {', '.join(PRESETS)})", "preset")
    preset = PRESETS[name]
    return with_noise(dataclasses.replace(SynthConfig(), **changes),
                      preset.noise_scale if noise_scale is None else noise_scale,
                      preset.failure_scale if failure_scale is None else failure_scale)


def with_noise(config: SynthConfig, noise_scale: float | None = None,
               failure_scale: float | None = None) -> SynthConfig:
    """``config`` with the estimator's noise and/or every failure rate rescaled.

    Args:
        noise_scale: new :attr:`ObservationModel.noise_scale`.
        failure_scale: multiplies every failure rate (1 = unchanged, 0 = none).
    """
    obs = config.observation
    changes: dict = {}
    if noise_scale is not None:
        if not (np.isfinite(noise_scale) and noise_scale >= 0):
            raise InputError(f"is {noise_scale} (expected a number >= 0)", "noise")
        changes["noise_scale"] = float(noise_scale)
    if failure_scale is not None:
        if not (np.isfinite(failure_scale) and failure_scale >= 0):
            raise InputError(f"is {failure_scale} (expected a number >= 0)", "failures")
        for name in ("fast_arm_rate", "swap_rate", "pair_swap_rate", "miss_rate", "garbage_rate"):
            rate = getattr(obs, name) * failure_scale
            if rate > 1:
                raise InputError(f"makes {name} {rate:g} (expected a probability <= 1)", "failures")
            changes[name] = rate
    return dataclasses.replace(config, observation=dataclasses.replace(obs, **changes))


__all__ = ["DEFAULT_PRESET", "PRESETS", "SessionSpec", "Subject", "SynthConfig", "SynthPreset", "TEST_SESSION",
           "TRAIN_DAYS", "TRAIN_SETUPS", "choose_subjects", "generate", "preset_config", "render_split", "training_sessions",
           "with_noise"]
