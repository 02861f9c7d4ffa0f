"""Human bodies from real anthropometry, posed as 3D COCO-17 joint centres.

The bundled table ``perception/data/ansur2_subset.csv`` holds 6,068 people of
ANSUR II (see ``perception/data/PROVENANCE.md``). Its skin-surface landmarks
(acromion, radiale, stylion, trochanterion, …) are not the points a pose
estimator finds: an estimator's COCO keypoints approximate **joint centres**.
:class:`JointCentreModel` maps one onto the other, with every fraction named
and justified, and :class:`Body` holds one person's joint-centre geometry.

Body frame
----------
All 3D points here are in the *body frame*, in metres, right-handed:

- origin on the ground, midway between the two ankle joint centres (between
  the feet);
- ``x`` toward the person's **left**;
- ``y`` **up** (the ground is ``y = 0``);
- ``z`` **forward**, the direction the person's feet and pelvis face.

A camera in front of the person therefore sits at positive ``z`` and looks
along ``-z`` (see :func:`perception.camera.body_to_camera`); the person's left
keypoints then appear on the image's right, as COCO expects for a frontal
view.

Posture
-------
:meth:`Body.sample_poses` (and :func:`pose_keypoints` for many bodies at
once) return ``(n, 17, 3)`` points for a standing, front-facing person with
natural per-frame variation drawn from :class:`PostureParams`: arm abduction,
shoulder flexion, elbow flexion and humeral rotation per side, stance width
and knee flexion per side, a small torso lean / side bend / twist and head
motion. ``gear=True`` models a diver's BCD and tank: an estimator places the
shoulder keypoints slightly wider and higher on the bulky harness.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .keypoints import KP, NUM_KEYPOINTS

ANSUR_PATH = Path(__file__).parent / "data" / "ansur2_subset.csv"

#: Columns of the bundled table (all in mm, except interpupillarybreadth in 0.1 mm).
ANSUR_COLUMNS: tuple[str, ...] = (
    "subject_id", "sex", "stature", "biacromialbreadth", "bideltoidbreadth", "hipbreadth",
    "bicristalbreadth", "acromionradialelength", "radialestylionlength", "trochanterionheight",
    "lateralfemoralepicondyleheight", "acromialheight", "tibialheight", "lateralmalleolusheight",
    "wristheight", "headbreadth", "headlength", "tragiontopofhead", "interpupillarybreadth",
    "mentonsellionlength",
)


@functools.lru_cache(maxsize=1)
def load_ansur() -> np.ndarray:
    """The bundled ANSUR II subset as a read-only numpy structured array.

    ``table["stature"]`` is a column (mm), ``table[i]`` one person, usable by
    :meth:`Body.from_ansur`. Rows: 4,082 men then 1,986 women; ``sex`` is
    ``"M"`` or ``"F"``.
    """
    return _read_ansur(str(ANSUR_PATH))


#: Column types of the ANSUR table: every measurement is a whole number of mm.
_ANSUR_DTYPE = np.dtype([(name, "U1" if name == "sex" else "<i8") for name in ANSUR_COLUMNS])


@functools.lru_cache(maxsize=2)
def _read_ansur(path: str) -> np.ndarray:
    """Parse the ANSUR CSV once per path (the array is read-only, so it is shared).

    The columns' types are known, so the file is split with plain string
    operations and converted in one call (np.genfromtxt's type guessing takes
    ~0.5 s on these 6,068 rows).
    """
    with open(path, encoding="utf-8") as f:
        lines = f.read().splitlines()
    header = tuple(name.strip() for name in lines[0].split(",")) if lines else ()
    if header != ANSUR_COLUMNS:
        raise InputError(f"columns are {header} (expected {ANSUR_COLUMNS})", path)
    rows = [line.split(",") for line in lines[1:] if line.strip()]
    sex_col = ANSUR_COLUMNS.index("sex")
    for number, row in enumerate(rows, start=2):
        if len(row) != len(ANSUR_COLUMNS) or row[sex_col].strip() not in ("M", "F"):
            raise InputError(f"has {len(row)} fields, sex {row[sex_col] if len(row) > sex_col else None!r} "
                             f"(expected {len(ANSUR_COLUMNS)} fields, sex M or F)", f"{path} line {number}")
    table = np.empty(len(rows), dtype=_ANSUR_DTYPE)
    table["sex"] = [row[sex_col].strip() for row in rows]
    numeric = [name for name in ANSUR_COLUMNS if name != "sex"]
    try:
        values = np.array([row[:sex_col] + row[sex_col + 1:] for row in rows], dtype=np.int64)
    except ValueError as exc:
        raise InputError(f"has a value that is not a whole number ({exc})", path) from None
    for j, name in enumerate(numeric):
        table[name] = values[:, j]
    table.flags.writeable = False
    return table


_SEX_CODES = {"m": "M", "male": "M", "man": "M", "men": "M",
              "f": "F", "female": "F", "woman": "F", "women": "F"}


def sample_subjects(n: int, rng: np.random.Generator, sex: str | None = None) -> np.ndarray:
    """``n`` different people drawn at random from the bundled table.

    Args:
        n: how many people (without replacement).
        rng: the random generator (so a seed fixes the choice).
        sex: ``None`` for anyone, else ``"M"``/``"male"`` or ``"F"``/``"female"``.

    Returns:
        A structured array of ``n`` rows (see :func:`load_ansur`).
    """
    table = load_ansur()
    if sex is not None:
        code = _SEX_CODES.get(str(sex).strip().lower())
        if code is None:
            raise InputError(f"is {sex!r} (expected 'male', 'female' or nothing for both)", "sex")
        table = table[table["sex"] == code]
    if not 0 <= n <= len(table):
        raise InputError(f"asks for {n} people (expected 0..{len(table)} from the ANSUR table)",
                         "number of subjects")
    return table[np.sort(rng.choice(len(table), size=n, replace=False))]


@dataclass(frozen=True)
class JointCentreModel:
    """How ANSUR skin-surface landmarks map onto the joint centres a pose
    estimator's keypoints approximate. Fractions are of the named measurement.
    """

    shoulder_width_fraction: float = 0.86
    """Distance between the glenohumeral joint centres / biacromial breadth.
    The acromion tips are lateral and above the humeral heads; the joint
    centres sit ~25–30 mm inside each tip."""
    shoulder_drop_fraction: float = 0.13
    """Drop of the shoulder joint centre below the acromion / acromion–radiale
    length (≈ 40–45 mm for a man)."""
    elbow_drop_fraction: float = 0.03
    """Drop of the elbow flexion axis below radiale (the top of the radial
    head) / acromion–radiale length (≈ 10 mm)."""
    wrist_raise_fraction: float = 0.03
    """Rise of the wrist joint centre above the radial styloid tip (stylion) /
    radiale–stylion length (≈ 8 mm)."""
    hip_width_fraction: float = 0.48
    """Distance between the hip joint centres / hip breadth (the widest
    buttock/trochanter breadth); joint centres sit at ≈ 0.45–0.5 of it. The
    hip joint centre is level with the tip of the greater trochanter
    (trochanterion), so its height is the trochanterion height."""
    ear_width_fraction: float = 0.92
    """Distance between the tragions / maximum head breadth."""
    eye_above_tragion_fraction: float = 0.15
    """Height of the pupils above the tragion / menton–sellion length (the
    Frankfurt plane passes through tragion and the lower orbit rim)."""
    nose_below_eyes_fraction: float = 0.38
    """Drop of the nose tip below the pupils / menton–sellion length."""
    eye_forward_fraction: float = 0.42
    """Pupils in front of the tragion / head length."""
    nose_forward_fraction: float = 0.55
    """Nose tip in front of the tragion / head length."""


_MM = 1e-3


@dataclass(frozen=True)
class Body:
    """One person's joint-centre geometry, in metres (see the module docstring).

    Heights are above the ground for the person standing upright with arms
    hanging; widths are between left and right joint centres. Use
    :meth:`from_ansur` to build one from real measurements.
    """

    subject_id: int
    sex: str
    stature: float
    shoulder_width: float
    shoulder_height: float
    hip_width: float
    hip_height: float
    upper_arm: float  #: shoulder to elbow joint centre
    forearm: float  #: elbow to wrist joint centre
    thigh: float  #: hip to knee joint centre
    shank: float  #: knee to ankle joint centre
    ankle_height: float
    ear_width: float
    ear_height: float
    eye_width: float
    eye_height: float
    eye_forward: float
    nose_height: float
    nose_forward: float

    @classmethod
    def from_ansur(cls, row, model: JointCentreModel = JointCentreModel()) -> "Body":
        """Joint centres of one ANSUR person (a row of :func:`load_ansur` or any
        mapping from the ANSUR column names to millimetres)."""
        def mm(name: str) -> float:
            try:
                value = float(row[name])
            except (KeyError, ValueError, IndexError) as exc:
                raise InputError(f"lacks a numeric {name!r} ({exc})", "ANSUR row") from None
            if not np.isfinite(value) or value <= 0:
                raise InputError(f"{name!r} is {value} (expected a positive length in mm)", "ANSUR row")
            return value * _MM

        arl, rsl = mm("acromionradialelength"), mm("radialestylionlength")
        shoulder_height = mm("acromialheight") - model.shoulder_drop_fraction * arl
        elbow_height = mm("acromialheight") - arl - model.elbow_drop_fraction * arl
        wrist_height = mm("acromialheight") - arl - rsl + model.wrist_raise_fraction * rsl
        hip_height = mm("trochanterionheight")
        knee_height = mm("lateralfemoralepicondyleheight")
        ankle_height = mm("lateralmalleolusheight")
        ear_height = mm("stature") - mm("tragiontopofhead")
        face = mm("mentonsellionlength")
        eye_height = ear_height + model.eye_above_tragion_fraction * face
        return cls(
            subject_id=int(row["subject_id"]),
            sex=str(row["sex"]),
            stature=mm("stature"),
            shoulder_width=model.shoulder_width_fraction * mm("biacromialbreadth"),
            shoulder_height=shoulder_height,
            hip_width=model.hip_width_fraction * mm("hipbreadth"),
            hip_height=hip_height,
            upper_arm=shoulder_height - elbow_height,
            forearm=elbow_height - wrist_height,
            thigh=hip_height - knee_height,
            shank=knee_height - ankle_height,
            ankle_height=ankle_height,
            ear_width=model.ear_width_fraction * mm("headbreadth"),
            ear_height=ear_height,
            eye_width=0.1 * mm("interpupillarybreadth"),  # released in tenths of a mm
            eye_height=eye_height,
            eye_forward=model.eye_forward_fraction * mm("headlength"),
            nose_height=eye_height - model.nose_below_eyes_fraction * face,
            nose_forward=model.nose_forward_fraction * mm("headlength"),
        )

    def rest_keypoints(self) -> np.ndarray:
        """``(17, 3)`` joint centres standing upright, arms straight down,
        legs straight under the hips, no gear."""
        zero = PoseAngles.zeros(1)
        zero = dataclasses.replace(zero, stance_left=np.zeros(1), stance_right=np.zeros(1))
        return pose_keypoints(stack_bodies([self]), zero)[0]

    def sample_poses(self, n: int, rng: np.random.Generator,
                     posture: "PostureParams | None" = None, *, gear: bool = False) -> np.ndarray:
        """``(n, 17, 3)`` body-frame joint centres with natural posture variation.

        Args:
            n: number of poses (frames).
            rng: random generator.
            posture: distributions of the posture angles (default
                :class:`PostureParams`).
            gear: wearing a diver's BCD/tank (widens the shoulder keypoints).
        """
        posture = posture or PostureParams()
        angles = sample_pose_angles(n, rng, posture)
        return pose_keypoints(stack_bodies([self], np.zeros(n, dtype=int)), angles,
                              gear=np.full(n, bool(gear)), posture=posture)


BODY_FIELDS = tuple(f.name for f in dataclasses.fields(Body) if f.name not in ("subject_id", "sex"))


def stack_bodies(bodies: Sequence[Body], index=None) -> dict[str, np.ndarray]:
    """Body measurements as ``(N,)`` arrays, one entry per pose.

    Args:
        bodies: the people.
        index: ``(N,)`` integer array choosing a body per pose (default: each
            body once, in order).
    """
    table = {name: np.array([getattr(b, name) for b in bodies], dtype=float) for name in BODY_FIELDS}
    if index is None:
        return table
    index = np.asarray(index, dtype=int)
    return {name: values[index] for name, values in table.items()}


@dataclass(frozen=True)
class PostureParams:
    """Distributions of a standing, front-facing posture (angles in degrees).

    Each ``*_mean``/``*_sd`` pair is a normal distribution per frame (per side
    for limbs), clipped to physically sensible ranges. ``habit_*`` are the SDs
    of a person's own, session-long offsets from the means (see
    :func:`sample_habits`): people stand in their own way.
    """

    arm_abduction_mean: float = 10.0
    """Upper arm away from the body in the frontal plane."""
    arm_abduction_sd: float = 4.0
    shoulder_flexion_mean: float = 0.0
    """Upper arm forward (+) / backward (−) in the sagittal plane."""
    shoulder_flexion_sd: float = 5.0
    elbow_flexion_mean: float = 12.0
    """Forearm bent forward from the straight arm; clipped to [0, 120]. Seen
    from the front a bent forearm looks short: past ≈ 40° the upper/lower arm
    ratio leaves the pose filter's range, so relaxed standing stays below."""
    elbow_flexion_sd: float = 6.0
    humeral_rotation_sd: float = 10.0
    """Rotation of the elbow's bending plane: + turns the forearm toward the
    body's midline."""
    stance_mean: float = 0.04
    """Ankle joint centre outward of its hip joint centre, metres per side
    (feet a little apart); clipped so the feet never cross."""
    stance_sd: float = 0.02
    knee_flexion_mean: float = 4.0
    """Knee bend; clipped to [0, 30]."""
    knee_flexion_sd: float = 3.0
    torso_lean_sd: float = 3.0
    """Upper body forward (+) / backward about the hips."""
    torso_side_bend_sd: float = 2.0
    """Upper body toward the person's left (+) / right."""
    torso_twist_sd: float = 4.0
    """Upper body yaw relative to the pelvis (+ turns the chest to the left)."""
    head_yaw_sd: float = 8.0
    """Head turn (+ to the left)."""
    head_pitch_sd: float = 5.0
    """Head nod (+ looks down)."""
    habit_arm_abduction_sd: float = 4.0
    habit_elbow_flexion_sd: float = 4.0
    habit_stance_sd: float = 0.02
    habit_torso_lean_sd: float = 1.5
    gear_shoulder_widening: float = 0.02
    """With gear: each shoulder keypoint moves outward by this (metres)."""
    gear_shoulder_raise: float = 0.01
    """With gear: each shoulder keypoint moves up by this (metres)."""

    @classmethod
    def for_role(cls, role: str) -> "PostureParams":
        """Defaults per role: a diver's BCD holds the arms further out and the
        elbows more bent than a swimmer's."""
        if role == "diver":
            return cls(arm_abduction_mean=16.0, elbow_flexion_mean=15.0)
        if role == "swimmer":
            return cls(arm_abduction_mean=8.0, elbow_flexion_mean=10.0)
        raise InputError(f"is {role!r} (expected 'diver' or 'swimmer')", "role")


@dataclass
class PoseAngles:
    """One posture per pose, as ``(N,)`` arrays (angles in **radians**,
    stance in metres). See :class:`PostureParams` for the meaning of each."""

    abduction_left: np.ndarray
    abduction_right: np.ndarray
    flexion_left: np.ndarray
    flexion_right: np.ndarray
    elbow_left: np.ndarray
    elbow_right: np.ndarray
    rotation_left: np.ndarray
    rotation_right: np.ndarray
    stance_left: np.ndarray
    stance_right: np.ndarray
    knee_left: np.ndarray
    knee_right: np.ndarray
    torso_lean: np.ndarray
    torso_side_bend: np.ndarray
    torso_twist: np.ndarray
    head_yaw: np.ndarray
    head_pitch: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> "PoseAngles":
        return cls(**{f.name: np.zeros(n) for f in dataclasses.fields(cls)})

    def __len__(self) -> int:
        return len(self.abduction_left)


def sample_habits(n: int, rng: np.random.Generator, posture: PostureParams) -> dict[str, np.ndarray]:
    """Per-person (per-session) posture offsets, ``(n,)`` each, in degrees
    (stance in metres), for :func:`sample_pose_angles`'s ``habits``."""
    return {
        "arm_abduction": rng.normal(0.0, posture.habit_arm_abduction_sd, n),
        "elbow_flexion": rng.normal(0.0, posture.habit_elbow_flexion_sd, n),
        "stance": rng.normal(0.0, posture.habit_stance_sd, n),
        "torso_lean": rng.normal(0.0, posture.habit_torso_lean_sd, n),
    }


def sample_pose_angles(n: int, rng: np.random.Generator, posture: PostureParams,
                       habits: Mapping[str, np.ndarray] | None = None) -> PoseAngles:
    """Draw ``n`` postures.

    Args:
        n: number of poses.
        rng: random generator.
        posture: the distributions.
        habits: optional per-pose offsets of the means (``(n,)`` arrays or
            scalars, keys as returned by :func:`sample_habits`).
    """
    habits = habits or {}
    h = {k: np.broadcast_to(np.asarray(habits.get(k, 0.0), dtype=float), (n,))
         for k in ("arm_abduction", "elbow_flexion", "stance", "torso_lean")}
    p = posture

    def normal(mean, sd, low=-np.inf, high=np.inf):
        return np.clip(rng.normal(mean, sd, n), low, high)

    rad = np.deg2rad
    abd = [rad(normal(p.arm_abduction_mean + h["arm_abduction"], p.arm_abduction_sd, -5.0, 60.0))
           for _ in range(2)]
    flex = [rad(normal(p.shoulder_flexion_mean, p.shoulder_flexion_sd, -30.0, 45.0)) for _ in range(2)]
    elbow = [rad(normal(p.elbow_flexion_mean + h["elbow_flexion"], p.elbow_flexion_sd, 0.0, 120.0))
             for _ in range(2)]
    rot = [rad(normal(0.0, p.humeral_rotation_sd, -45.0, 45.0)) for _ in range(2)]
    stance = [normal(p.stance_mean + h["stance"], p.stance_sd, -0.05, 0.4) for _ in range(2)]
    knee = [rad(normal(p.knee_flexion_mean, p.knee_flexion_sd, 0.0, 30.0)) for _ in range(2)]
    return PoseAngles(
        abduction_left=abd[0], abduction_right=abd[1], flexion_left=flex[0], flexion_right=flex[1],
        elbow_left=elbow[0], elbow_right=elbow[1], rotation_left=rot[0], rotation_right=rot[1],
        stance_left=stance[0], stance_right=stance[1], knee_left=knee[0], knee_right=knee[1],
        torso_lean=rad(normal(h["torso_lean"], p.torso_lean_sd, -20.0, 20.0)),
        torso_side_bend=rad(normal(0.0, p.torso_side_bend_sd, -15.0, 15.0)),
        torso_twist=rad(normal(0.0, p.torso_twist_sd, -30.0, 30.0)),
        head_yaw=rad(normal(0.0, p.head_yaw_sd, -60.0, 60.0)),
        head_pitch=rad(normal(0.0, p.head_pitch_sd, -40.0, 40.0)),
    )


def _rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` right-handed rotations by ``angle`` about body axis 0/1/2."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r[..., axis, axis] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., i, j] = -s
    r[..., j, i] = s
    return r


def _rotate(points: np.ndarray, rotation: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Rotate ``(N, K, 3)`` points by ``(N, 3, 3)`` about ``(N, 3)`` centres."""
    return np.einsum("nij,nkj->nki", rotation, points - centre[:, None]) + centre[:, None]


def pose_keypoints(dims: Mapping[str, np.ndarray], angles: PoseAngles, *,
                   gear=None, posture: PostureParams | None = None) -> np.ndarray:
    """Body-frame joint centres ``(N, 17, 3)`` for ``N`` bodies in ``N`` postures.

    Args:
        dims: ``(N,)`` arrays per :class:`Body` field (see :func:`stack_bodies`).
        angles: the postures.
        gear: ``(N,)`` booleans, diver gear on (default: none).
        posture: supplies the gear offsets (default :class:`PostureParams`).
    """
    n = len(angles)
    posture = posture or PostureParams()
    gear = np.zeros(n, bool) if gear is None else np.broadcast_to(np.asarray(gear, bool), (n,))
    d = {k: np.broadcast_to(np.asarray(v, float), (n,)) for k, v in dims.items()}
    out = np.zeros((n, NUM_KEYPOINTS, 3))
    hip_y = d["hip_height"]

    # Legs hang from the hip joint centres; pelvis centre at (0, hip_y, 0) for now.
    for side, s in (("left", 1.0), ("right", -1.0)):
        hip = np.stack([s * d["hip_width"] / 2, hip_y, np.zeros(n)], -1)
        leg = d["thigh"] + d["shank"]
        phi = np.arcsin(np.clip(getattr(angles, f"stance_{side}") / leg, -0.5, 0.5))
        half_knee = getattr(angles, f"knee_{side}") / 2
        thigh_dir = np.stack([s * np.sin(phi), -np.cos(phi) * np.cos(half_knee),
                              np.cos(phi) * np.sin(half_knee)], -1)
        shank_dir = thigh_dir * np.array([1.0, 1.0, -1.0])
        knee = hip + d["thigh"][:, None] * thigh_dir
        out[:, KP[f"{side}_hip"]] = hip
        out[:, KP[f"{side}_knee"]] = knee
        out[:, KP[f"{side}_ankle"]] = knee + d["shank"][:, None] * shank_dir

    # Upper body, built upright, then rotated about the pelvis centre.
    widen = np.where(gear, posture.gear_shoulder_widening, 0.0)
    raise_ = np.where(gear, posture.gear_shoulder_raise, 0.0)
    for side, s in (("left", 1.0), ("right", -1.0)):
        shoulder = np.stack([s * (d["shoulder_width"] / 2 + widen),
                             d["shoulder_height"] + raise_, np.zeros(n)], -1)
        beta = getattr(angles, f"abduction_{side}")
        gamma = getattr(angles, f"flexion_{side}")
        upper_dir = np.stack([s * np.sin(beta) * np.cos(gamma), -np.cos(beta) * np.cos(gamma),
                              np.sin(gamma)], -1)
        # Unit vectors perpendicular to the upper arm: forward-most and medial.
        forward = np.stack([-s * np.sin(beta) * np.sin(gamma), np.cos(beta) * np.sin(gamma),
                            np.cos(gamma)], -1)
        medial = s * np.cross(upper_dir, forward)
        rho = getattr(angles, f"rotation_{side}")[:, None]
        bend_dir = np.cos(rho) * forward + np.sin(rho) * medial
        eps = getattr(angles, f"elbow_{side}")[:, None]
        fore_dir = np.cos(eps) * upper_dir + np.sin(eps) * bend_dir
        elbow = shoulder + d["upper_arm"][:, None] * upper_dir
        out[:, KP[f"{side}_shoulder"]] = shoulder
        out[:, KP[f"{side}_elbow"]] = elbow
        out[:, KP[f"{side}_wrist"]] = elbow + d["forearm"][:, None] * fore_dir

    zeros = np.zeros(n)
    out[:, KP["left_ear"]] = np.stack([d["ear_width"] / 2, d["ear_height"], zeros], -1)
    out[:, KP["right_ear"]] = np.stack([-d["ear_width"] / 2, d["ear_height"], zeros], -1)
    out[:, KP["left_eye"]] = np.stack([d["eye_width"] / 2, d["eye_height"], d["eye_forward"]], -1)
    out[:, KP["right_eye"]] = np.stack([-d["eye_width"] / 2, d["eye_height"], d["eye_forward"]], -1)
    out[:, KP["nose"]] = np.stack([zeros, d["nose_height"], d["nose_forward"]], -1)

    head = [KP[k] for k in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")]
    head_centre = np.stack([zeros, d["ear_height"], zeros], -1)
    head_turn = _rotation(1, angles.head_yaw) @ _rotation(0, angles.head_pitch)
    out[:, head] = _rotate(out[:, head], head_turn, head_centre)

    upper = head + [KP[f"{side}_{j}"] for side in ("left", "right")
                    for j in ("shoulder", "elbow", "wrist")]
    pelvis = np.stack([zeros, hip_y, zeros], -1)
    torso_turn = (_rotation(1, angles.torso_twist) @ _rotation(0, angles.torso_lean)
                  @ _rotation(2, -angles.torso_side_bend))
    out[:, upper] = _rotate(out[:, upper], torso_turn, pelvis)

    # Stand on the ground: the lower ankle at its height, origin between the ankles.
    ankles = out[:, [KP["left_ankle"], KP["right_ankle"]]]
    shift = np.stack([-ankles[:, :, 0].mean(1),
                      d["ankle_height"] - ankles[:, :, 1].min(1),
                      -ankles[:, :, 2].mean(1)], -1)
    return out + shift[:, None]


__all__ = [
    "ANSUR_COLUMNS", "ANSUR_PATH", "Body", "JointCentreModel", "PoseAngles", "PostureParams",
    "load_ansur", "pose_keypoints", "sample_habits", "sample_pose_angles", "sample_subjects",
    "stack_bodies",
]
