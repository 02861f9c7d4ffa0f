# Offline framework (paper §III-B-1): the models were trained before the
# dive (models/, from the synthetic set) and the target is pre-assigned.
# The robot searches, approaches the first diver it sees, collects F
# filtered poses, identifies the diver and either concludes or yaws away to
# the next diver — until every diver of the scene has been checked.
#
# It flies the simulated BlueROV2 (an in-process ArduSub simulator, over real
# MAVLink on 127.0.0.1, in lock-step with the simulated clock) among three
# divers: the ANSUR II people the models were trained on.
#
#   diverid run      mission/missions/offline.yaml                 # seconds, not minutes
#   diverid run      mission/missions/offline.yaml --set parameters.target=diver_1
#   diverid validate mission/missions/offline.yaml
#   diverid graph    mission/missions/offline.yaml
#
# On a robot: set parameters.clock to real and vehicle.connection to its
# MAVLink (a BlueROV2 sends to udpin:0.0.0.0:14550), and pick a camera backend.
# Copy this file and edit the parameters to make your own mission.
version: 1
mission: offline-three-divers
framework: offline
description: Find diver_3 among three divers with the pre-trained All_NN_SVM models.

parameters:
  F: 50                      # filtered poses (45 ADRs each) per diver
  approach_distance: 2.0     # m kept from the diver while collecting
  approach_tolerance: 0.3    # m
  hold_time: 2.0             # s the distance must be held before collecting
  divers: 3                  # divers in the scene (known a priori)
  target: diver_3            # the models' label of the diver to find
  model: All_NN_SVM
  models_dir: ../../models   # relative to this file
  reject_threshold: 0.5
  reject_novelty: 1.0        # open set: a diver farther than this (cross-session radii) from all known is nobody known
  tick_rate: 20.0            # Hz of the control loop
  seed: 7
  clock: simulated           # real on a robot
  max_duration: 300.0        # s, failsafe
  log_rate: 5.0              # Hz of vehicle/DRP samples in the log (for diverid plot)

vehicle:
  driver: mavlink            # ArduSub: a BlueROV2, or the simulator
  connection: udpin:0.0.0.0:14550   # with the real clock; the simulated one uses free loopback ports
  gcs_system_id: 255
  control_rate: 20.0         # Hz of MANUAL_CONTROL (ArduSub's pilot failsafe: 3 s)
  link_timeout: 3.0

perception:
  backend: sim               # sim | mediapipe | onnx | scripted
  camera: sim
  camera_rate: 10.0          # Hz of pose estimates (an onboard HRNet-class estimator)
  drp_stale_after: 1.0       # s
  filter: {hw_min: 10, k_th: 10, sw_min: 10}   # px, the paper's pose-filter thresholds

control:
  surge: {kp: 0.4, ki: 0.0, kd: 0.4, limit: 0.5}   # on distance error (m)
  yaw:   {kp: 1.0, ki: 0.0, kd: 0.1, limit: 0.5}   # on bearing (rad)
  heave: {kp: 5.0, ki: 0.0, kd: 0.0, limit: 0.8}   # on elevation (rad); ALT_HOLD ignores |heave| < 0.5
  search: {pattern: spin, yaw_rate: 0.3}
  angle_yaw: {angle_deg: 60, yaw_rate: 0.4}

# The simulated water: the models' divers, placed around the start from the seed.
simulator:
  bodies: models             # the people the models were trained on (models/subjects.json)
  divers: [diver_1, diver_2, diver_3]
  distance_min: 3.0          # m from the vehicle's start
  distance_max: 6.0          # all within sight of each other (visibility 12 m)
  depth: 2.5                 # m, the vehicle's and the divers'
  camera: 1080p

# A new target can also be given during the mission, e.g.:
# events:
#   - {at: 30.0, set: {target: diver_1}}

states:
  INIT:
    class: Init
    params: {arm: true, mode: ALT_HOLD}
    transitions: {ready: FIND_DIVER}

  FIND_DIVER:                        # SEARCH → APPROACH → DATA_COLLECTION
    mission: find_diver.yaml
    transitions:
      collected: IDENTIFICATION      # F poses, models ready: identify the diver
      unusable: ANGLE_YAW            # no usable pose in time: next diver
      not_found: CONCLUSION          # nobody (left) to find

  IDENTIFICATION:
    class: Identification
    transitions:
      target_found: CONCLUSION
      not_target: ANGLE_YAW
      all_checked: CONCLUSION

  ANGLE_YAW:
    class: AngleYaw
    timeout: {after: 20, outcome: done}   # without heading telemetry
    transitions: {done: FIND_DIVER}

  CONCLUSION:
    class: Conclusion
    params: {disarm: true}
