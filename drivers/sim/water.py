"""How hard the simulated water is: the difficulty presets and every knob.

:class:`WaterConditions` holds everything about a dive that makes seeing and
identifying divers hard, one field per knob; :data:`PRESETS` names three
levels (``calm``, ``pool``, ``open_water``). ``calm`` is the simulator as it
always was (the training set's estimator model, upright divers that face the
robot, clear water, no strangers, still water, a perfect camera): every knob
at its neutral value, so the code paths of the other knobs do not run and a
``calm`` mission is what it was, byte for byte.

The knobs, by what they model (rates are probabilities per frame unless
stated):

Pose estimator on underwater footage (another session than the training set:
other camera, other distances, other noise) —
:class:`perception.observation.ObservationModel` fields:
``noise_scale`` (keypoint SD in COCO OKS units, the training set's is 0.1),
``pixel_noise`` (px), ``fast_arm_rate`` (per arm), ``swap_rate`` (whole body
left/right), ``pair_swap_rate`` (one left/right pair), ``miss_rate`` (per
keypoint), ``garbage_rate`` (whole pose scattered).

Divers not upright and not always facing (:class:`DiverBehaviour`): time is
cut into ``behaviour_period_s`` slots; in each slot a diver independently
hovers at a tilt (pitch and roll, SD ``tilt_deg``), swims horizontally
(pitched 80° forward, with probability ``horizontal_rate``) or turns away
(100–180° off its heading, with probability ``turn_away_rate``); it moves
smoothly from one slot's attitude to the next. Bubbles: every breath
(``breath_period_s``, per-diver jitter) a diver exhales; with probability
``bubble_rate`` the bubbles cross the camera's view of its head and shoulders
for ``bubble_duration_s`` (those keypoints are not reported).

Turbidity (:class:`Turbidity`): the visibility is ``visibility_m`` at the
surface, loses ``visibility_depth_loss`` of itself per metre of depth and
varies over time by ``visibility_variation`` (relative amplitude, period
``visibility_period_s``, seeded phase). Divers beyond it are not seen; keypoint
noise grows by ``turbidity_noise`` (OKS units) times ``(range / visibility)²``;
detection confidence falls by ``exp(-attenuation · range / visibility)``;
``pose_max_range_m`` is the range beyond which a person gives a box only.

Occlusion: ``mutual_occlusion`` — keypoints of a diver behind another one
(farther along the camera's axis) that fall on the nearer one's silhouette
are not reported; divers partly out of frame lose the keypoints outside the
image (always on).

Crowd: ``strangers`` ANSUR II people the models never saw, in dive gear, and
``swimmers`` never-seen people without gear (a swimmer's posture), among the
divers; all of them placed within ``arc_deg`` of bearing around the start
(360: evenly around it; less: several in view at once).

Current: a steady ``current_speed`` (m/s) toward ``current_direction_deg``
(clockwise from north; None: drawn from the seed) plus gusts of
``gust_speed`` (m/s, two seeded sinusoids of period about ``gust_period_s``,
along and across the current) carry the water and the vehicle with it
(:class:`WaterCurrent`; :attr:`drivers.sim.dynamics.VehicleDynamics.water_velocity`).

Camera: frames reach the pose backend ``latency_s`` after capture, and each
frame is lost with probability ``frame_drop_rate``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from perception.errors import InputError
from perception.observation import ObservationModel

#: The estimator knobs, named as the :class:`ObservationModel` fields they set.
ESTIMATOR_KNOBS = ("noise_scale", "pixel_noise", "fast_arm_rate", "swap_rate", "pair_swap_rate",
                   "miss_rate", "garbage_rate")
_RATES = ("fast_arm_rate", "swap_rate", "pair_swap_rate", "miss_rate", "garbage_rate",
          "horizontal_rate", "turn_away_rate", "bubble_rate", "frame_drop_rate")


@dataclass(frozen=True)
class WaterConditions:
    """Every knob of the simulated water (see the module docstring for what each models)."""

    # the pose estimator underwater (ObservationModel fields; calm: the training set's own)
    noise_scale: float = ObservationModel.noise_scale
    pixel_noise: float = ObservationModel.pixel_noise
    fast_arm_rate: float = ObservationModel.fast_arm_rate
    swap_rate: float = ObservationModel.swap_rate
    pair_swap_rate: float = ObservationModel.pair_swap_rate
    miss_rate: float = ObservationModel.miss_rate
    garbage_rate: float = ObservationModel.garbage_rate
    # divers' attitude and bubbles
    tilt_deg: float = 0.0
    horizontal_rate: float = 0.0
    turn_away_rate: float = 0.0
    behaviour_period_s: float = 8.0
    bubble_rate: float = 0.0
    breath_period_s: float = 4.5
    bubble_duration_s: float = 0.8
    # turbidity
    visibility_m: float = 12.0
    visibility_depth_loss: float = 0.0
    visibility_variation: float = 0.0
    visibility_period_s: float = 60.0
    turbidity_noise: float = 0.0
    attenuation: float = 0.0
    pose_max_range_m: float = 6.0
    # occlusion and crowd
    mutual_occlusion: bool = False
    strangers: int = 0
    swimmers: int = 0
    arc_deg: float = 360.0
    # current
    current_speed: float = 0.0
    current_direction_deg: float | None = None
    gust_speed: float = 0.0
    gust_period_s: float = 20.0
    # camera
    latency_s: float = 0.0
    frame_drop_rate: float = 0.0

    def __post_init__(self):
        for name in _RATES:
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InputError(f"is {getattr(self, name)!r} (expected a probability in [0, 1])",
                                 f"water.{name}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, (int, float)) and not isinstance(value, bool) and value < 0:
                raise InputError(f"is {value!r} (expected >= 0)", f"water.{f.name}")

    def replace(self, **changes) -> "WaterConditions":
        """These conditions with ``changes`` (None values are ignored)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def observation(self) -> ObservationModel:
        """The pose estimator's error model in this water."""
        return dataclasses.replace(ObservationModel(),
                                   **{k: getattr(self, k) for k in ESTIMATOR_KNOBS})

    def behaviour(self) -> "DiverBehaviour | None":
        """The divers' attitude and bubbles (None when they stand upright, facing, bubble-free)."""
        b = DiverBehaviour(tilt_deg=self.tilt_deg, horizontal_rate=self.horizontal_rate,
                           turn_away_rate=self.turn_away_rate, period_s=self.behaviour_period_s,
                           bubble_rate=self.bubble_rate, breath_period_s=self.breath_period_s,
                           bubble_duration_s=self.bubble_duration_s)
        return b if b.active else None

    def turbidity(self) -> "Turbidity":
        return Turbidity(self.visibility_m, self.visibility_depth_loss, self.visibility_variation,
                         self.visibility_period_s)

    def water_current(self, seed: int) -> "WaterCurrent | None":
        """The current (None in still water)."""
        if self.current_speed == 0 and self.gust_speed == 0:
            return None
        return WaterCurrent(self.current_speed, self.current_direction_deg, self.gust_speed,
                            self.gust_period_s, seed=seed)


@dataclass(frozen=True)
class DiverBehaviour:
    """Divers' attitude over time and their bubbles (see :mod:`drivers.sim.water`)."""

    tilt_deg: float = 0.0
    horizontal_rate: float = 0.0
    turn_away_rate: float = 0.0
    period_s: float = 8.0
    bubble_rate: float = 0.0
    breath_period_s: float = 4.5
    bubble_duration_s: float = 0.8

    @property
    def active(self) -> bool:
        return bool(self.tilt_deg or self.horizontal_rate or self.turn_away_rate
                    or self.bubble_rate)

    @property
    def attitude(self) -> bool:
        """Divers tilt, swim horizontally or turn away."""
        return bool(self.tilt_deg or self.horizontal_rate or self.turn_away_rate)


#: Pitch of a diver swimming horizontally (prone, head forward), degrees.
HORIZONTAL_PITCH_DEG = 80.0


@dataclass(frozen=True)
class Turbidity:
    """Visibility varying with depth and time.

    ``visibility(t, depth) = visibility_m · max(1 - depth_loss · depth, 0.2)
    · (1 + variation · sin(2π t / period_s + phase))``, at least 0.5 m.
    """

    visibility_m: float = 12.0
    depth_loss: float = 0.0
    variation: float = 0.0
    period_s: float = 60.0
    phase: float = 0.0

    @property
    def varies(self) -> bool:
        return bool(self.depth_loss or self.variation)

    def visibility(self, t: float, depth: float) -> float:
        if not self.varies:
            return self.visibility_m
        v = self.visibility_m * max(1.0 - self.depth_loss * max(depth, 0.0), 0.2)
        v *= 1.0 + self.variation * math.sin(2 * math.pi * t / self.period_s + self.phase)
        return max(v, 0.5)


class WaterCurrent:
    """A steady current plus gusts: the water's ``(north, east)`` velocity over time.

    Args:
        speed: steady speed, m/s.
        direction_deg: where it flows to, clockwise from north; None: drawn from ``seed``.
        gust_speed: amplitude of the gusts, m/s (two sinusoids along and across
            the current, periods ``gust_period_s`` and 0.63 of it, seeded phases).
        gust_period_s: their period.
        seed: fixes the direction (when not given) and the phases.
    """

    def __init__(self, speed: float, direction_deg: float | None = None, gust_speed: float = 0.0,
                 gust_period_s: float = 20.0, *, seed: int = 0):
        rng = np.random.default_rng([int(seed), 11])
        draws = rng.random(4)
        self.speed = float(speed)
        self.direction = (math.radians(direction_deg) if direction_deg is not None
                          else 2 * math.pi * float(draws[0]))
        self.gust_speed = float(gust_speed)
        self.omega = (2 * math.pi / gust_period_s, 2 * math.pi / (0.63 * gust_period_s))
        self.phase = (2 * math.pi * float(draws[1]), 2 * math.pi * float(draws[2]))

    def velocity(self, t: float) -> tuple[float, float]:
        """``(north, east)`` water velocity at ``t``, m/s."""
        along = self.speed + self.gust_speed * 0.7 * math.sin(self.omega[0] * t + self.phase[0])
        across = self.gust_speed * 0.7 * math.sin(self.omega[1] * t + self.phase[1])
        c, s = math.cos(self.direction), math.sin(self.direction)
        return (along * c - across * s, along * s + across * c)


#: The named difficulties. ``calm`` is every knob at its neutral value (the
#: simulator as it always was); ``pool`` a swimming pool's test dive (the
#: paper's robot trials); ``open_water`` a murky sea dive with a current.
PRESETS: dict[str, WaterConditions] = {
    "calm": WaterConditions(),
    "pool": WaterConditions(
        noise_scale=0.15, pixel_noise=2.0, fast_arm_rate=0.05, swap_rate=0.04,
        pair_swap_rate=0.04, miss_rate=0.01, garbage_rate=0.015,
        tilt_deg=8.0, horizontal_rate=0.05, turn_away_rate=0.05,
        bubble_rate=0.3,
        visibility_m=15.0, visibility_variation=0.05, turbidity_noise=0.05, attenuation=0.3,
        mutual_occlusion=True, strangers=1, swimmers=0, arc_deg=180.0,
        current_speed=0.0, gust_speed=0.05,
        latency_s=0.1, frame_drop_rate=0.05),
    "open_water": WaterConditions(
        noise_scale=0.25, pixel_noise=3.0, fast_arm_rate=0.08, swap_rate=0.06,
        pair_swap_rate=0.06, miss_rate=0.03, garbage_rate=0.03,
        tilt_deg=15.0, horizontal_rate=0.12, turn_away_rate=0.12,
        bubble_rate=0.5,
        visibility_m=9.0, visibility_depth_loss=0.05, visibility_variation=0.25,
        turbidity_noise=0.15, attenuation=0.8, pose_max_range_m=5.0,
        mutual_occlusion=True, strangers=2, swimmers=1, arc_deg=150.0,
        current_speed=0.2, gust_speed=0.1,
        latency_s=0.2, frame_drop_rate=0.15),
}
DEFAULT_PRESET = "calm"


def preset(name: str) -> WaterConditions:
    if name not in PRESETS:
        raise InputError(f"is {name!r} (expected one of {', '.join(PRESETS)})", "preset")
    return PRESETS[name]


__all__ = ["DEFAULT_PRESET", "DiverBehaviour", "ESTIMATOR_KNOBS", "HORIZONTAL_PITCH_DEG", "PRESETS",
           "Turbidity", "WaterConditions", "WaterCurrent", "preset"]
