"""The simulator's own section of the mission file, ``simulator:``.

The ``sim`` perception backend and the ``mavlink`` vehicle driver (in
lock-step with the in-process simulator on the simulated clock,
:mod:`mission.integration.sim`) declare it and register it with themselves
(:meth:`mission.catalog.Catalog.add_perception` / ``add_vehicle``,
``sections={"simulator": ...}``); the loader accepts the sections the
catalog's parts declare, so a catalog without them refuses ``simulator:`` as
an unknown key. Standard library and :mod:`mission.fields` only: reading a
mission imports no simulator (the water presets' names are asked of
:mod:`drivers.sim.water` only when a mission names one).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from .declarations import LABEL_PATTERN
from .fields import Bool, Float, Int, ListOf, Nullable, SectionProblem, Str, param


_PRESET = " Default: the preset's."


def _water_presets() -> tuple[str, ...]:
    """The simulator's water presets, named by the simulator itself (imported
    only when a mission names one: a mission that does not, loads without it)."""
    from drivers.sim.water import PRESETS

    return tuple(PRESETS)


@dataclass(frozen=True)
class SimulatorSpec:
    """The simulated water behind vehicle.driver: mavlink and perception.backend: sim.

    Divers are real ANSUR II bodies: with ``bodies: models`` the people the
    offline models were trained on (``subjects.json`` in the models
    directory maps each label to its ANSUR II subject), with ``bodies: ansur``
    other people drawn from the seed. Unless ``world.divers`` places them,
    they stand around the vehicle's start at seeded bearings and distances,
    facing it, so the robot has to search for them.
    """

    bodies: str | None = param(Nullable(Str(choices=("models", "ansur"))), None,
                               "Who is in the water: 'models' (the divers the pre-trained models "
                               "know) or 'ansur' (other ANSUR II people); default: models offline, "
                               "ansur online.")
    divers: tuple[str, ...] | None = param(
        Nullable(ListOf(Str(pattern=LABEL_PATTERN, what="a diver label"), min_items=1)), None,
        "Labels of the divers in the water (bodies: models: the models' labels); default: "
        "parameters.divers of the models' divers, or ansur_<subject id> people.")
    distance_min: float = param(Float(exclusive_minimum=0, unit="m"), 3.0,
                                "Nearest a diver stands from the vehicle's start.")
    distance_max: float = param(Float(exclusive_minimum=0, unit="m"), 6.0,
                                "Farthest a diver stands from the vehicle's start.")
    depth: float = param(Float(minimum=0, maximum=100, unit="m"), 2.5,
                         "Depth of the vehicle at the start and of the divers' torso centres.")
    depth_jitter: float = param(Float(minimum=0, unit="m"), 0.3,
                                "The divers' depths vary by up to this much.")
    facing_jitter_deg: float = param(Float(0, 90, unit="deg"), 15.0,
                                     "Divers face the vehicle's start, give or take this much.")
    motion: str = param(Str(choices=("natural", "still")), "natural",
                        "natural: divers sway, bob and turn a little; still: postures only.")
    face_vehicle: bool = param(Bool(), True,
                               "Divers turn to face the vehicle once it comes within "
                               "attention_range, as divers working with a robot do.")
    attention_range: float = param(Float(exclusive_minimum=0, unit="m"), 8.0,
                                   "How close the vehicle must be for a diver to turn to it.")
    turn_rate_deg: float = param(Float(exclusive_minimum=0, maximum=360, unit="deg/s"), 20.0,
                                 "How fast a diver turns to face the vehicle.")
    camera: str = param(Str(choices=("1080p", "720p")), "1080p",
                        "Camera preset of the vehicle's camera (perception.camera presets).")
    camera_pitch_deg: float = param(Float(-90, 90, unit="deg"), 0.0,
                                    "Tilt of the camera on the vehicle, positive up.")
    boot: bool = param(Bool(), False,
                       "Start the simulated ArduSub just booted, at the mission's first instant "
                       "(as 'diverid sim --boot'): arming refused for ~2 s, depth modes refused "
                       "and status CRITICAL until an altitude estimate, LOCAL_POSITION_NED only "
                       "once an EKF origin exists; INIT waits up to vehicle.ready_timeout.")
    preset: str | None = param(Nullable(Str(choices=_water_presets)), None,
                        "Difficulty of the simulated water: calm (clear, upright divers facing "
                        "the robot, the training set's estimator, no strangers, still water: the "
                        "simulator as it always was), pool (a pool test dive: another session's "
                        "estimator noise, tilts and turns, bubbles, a stranger, several people in "
                        "view, camera latency and drops) or open_water (murky and moving: less "
                        "visibility varying with depth and time, more failures, strangers and a "
                        "swimmer, a current with gusts). Every knob below overrides the preset's "
                        "value (drivers.sim.water.PRESETS). Default (null): drivers.sim.water.DEFAULT_PRESET.")
    visibility: float | None = param(Nullable(Float(exclusive_minimum=0, unit="m")), None,
                            'Turbidity: underwater visibility at the surface; divers farther away are not seen at all (calm 12 m).' + _PRESET)
    pose_max_range: float | None = param(Nullable(Float(exclusive_minimum=0, unit="m")), None,
                            'Beyond this range the pose estimator gives a person box only (calm 6 m).' + _PRESET)
    noise_scale: float | None = param(Nullable(Float(0, 5)), None,
                            "Pose estimator underwater: keypoint noise SD in COCO OKS units (the training set's: 0.1)." + _PRESET)
    pixel_noise: float | None = param(Nullable(Float(0, 100, unit="px")), None,
                            "Keypoint noise independent of the person's size (blur, heatmap stride)." + _PRESET)
    fast_arm_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Per arm and frame: the arm moved fast and the wrist (and partly the elbow) is thrown off.' + _PRESET)
    swap_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Per frame: the whole body labelled left-for-right.' + _PRESET)
    pair_swap_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Per frame: one left/right pair of joints exchanged.' + _PRESET)
    miss_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Per keypoint and frame: the joint is not reported.' + _PRESET)
    garbage_rate: float | None = param(Nullable(Float(0, 1)), None,
                            "Per frame: the whole pose scattered over the person's box." + _PRESET)
    tilt_deg: float | None = param(Nullable(Float(0, 90, unit="deg")), None,
                            'Divers hover at a tilt: SD of their pitch (roll: half of it), drawn per behaviour slot.' + _PRESET)
    horizontal_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Share of behaviour slots a diver swims horizontally (pitched 80 deg).' + _PRESET)
    turn_away_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Share of behaviour slots a diver turns away (100-180 deg off its heading).' + _PRESET)
    behaviour_period_s: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=3600, unit="s")), None,
                            'Length of a behaviour slot (attitude changes smoothly between slots).' + _PRESET)
    bubble_rate: float | None = param(Nullable(Float(0, 1)), None,
                            "Share of breaths whose exhaled bubbles hide the diver's head and shoulders." + _PRESET)
    breath_period_s: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=60, unit="s")), None,
                            'Time between breaths.' + _PRESET)
    bubble_duration_s: float | None = param(Nullable(Float(0, 60, unit="s")), None,
                            "How long a breath's bubbles hide the joints." + _PRESET)
    visibility_depth_loss: float | None = param(Nullable(Float(0, 1)), None,
                            'Turbidity: share of the visibility lost per metre of depth.' + _PRESET)
    visibility_variation: float | None = param(Nullable(Float(0, 0.9)), None,
                            "Turbidity: relative amplitude of the visibility's variation over time." + _PRESET)
    visibility_period_s: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=86400, unit="s")), None,
                            'Period of that variation.' + _PRESET)
    turbidity_noise: float | None = param(Nullable(Float(0, 5)), None,
                            'Extra keypoint noise (OKS units) at the visibility range, growing with (range/visibility)^2.' + _PRESET)
    attenuation: float | None = param(Nullable(Float(0, 10)), None,
                            'Detection confidence falls by exp(-attenuation * range / visibility).' + _PRESET)
    mutual_occlusion: bool | None = param(Nullable(Bool()), None,
                            'Keypoints of a diver on the silhouette of a nearer one are not reported.' + _PRESET)
    strangers: int | None = param(Nullable(Int(0, 10)), None,
                            'ANSUR II people the models never saw, in dive gear, among the divers.' + _PRESET)
    swimmers: int | None = param(Nullable(Int(0, 10)), None,
                            'Never-seen people without gear (swimmer posture) among the divers.' + _PRESET)
    arc_deg: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=360, unit="deg")), None,
                            'Everyone stands within this arc of bearings from the start (360: evenly around it; less: several in view at once).' + _PRESET)
    current_speed: float | None = param(Nullable(Float(0, 2, unit="m/s")), None,
                            'Steady water current carrying the vehicle.' + _PRESET)
    current_direction_deg: float | None = param(Nullable(Float(0, 360, unit="deg")), None,
                            'Where the current flows to, clockwise from north (default: drawn from the seed).' + _PRESET)
    gust_speed: float | None = param(Nullable(Float(0, 2, unit="m/s")), None,
                            "Amplitude of the current's gusts (along and across it)." + _PRESET)
    gust_period_s: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=3600, unit="s")), None,
                            'Period of the gusts.' + _PRESET)
    latency_s: float | None = param(Nullable(Float(0, 5, unit="s")), None,
                            'Camera: a frame reaches the pose estimator this long after capture.' + _PRESET)
    frame_drop_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Camera: share of frames lost.' + _PRESET)

    def problems(self, where: str) -> Iterator[SectionProblem]:
        """The divers' distances make a range (``where``: the section's key)."""
        if self.distance_max < self.distance_min:
            yield ("distance_max",), f"{self.distance_max:g} m", \
                f"at least {where}.distance_min ({self.distance_min:g} m)"
