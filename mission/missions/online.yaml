# Online framework (paper §III-B-2): no pre-trained classifiers. The robot
# collects F filtered poses from each of the X divers in the scene (yawing
# away between them), trains the online models on the F·X × 45 ADRs on top
# of the pre-trained embedding (models/), gets a target (random, or given),
# and runs the offline logic with the new models from INIT.
#
# It flies the simulated BlueROV2 (in-process ArduSub simulator, real MAVLink
# on 127.0.0.1, lock-step with the simulated clock) among three divers it has
# never seen: ANSUR II people outside the training set.
#
#   diverid run mission/missions/online.yaml
#   diverid run mission/missions/online.yaml --set parameters.target=diver_A
version: 1
mission: online-three-divers
framework: online
description: Meet three divers, train the online models, then find a randomly assigned target.

parameters:
  F: 50                      # filtered poses (45 ADRs each) per diver
  approach_distance: 2.0     # m kept from the diver while collecting
  approach_tolerance: 0.3    # m
  hold_time: 2.0             # s the distance must be held before collecting
  divers: 3                  # divers in the scene (known a priori)
  target: random             # or diver_A, diver_B, ... in the order the robot meets them
  model: All_NN_SVM          # trained online on the pre-trained embedding
  models_dir: ../../models   # relative to this file
  reject_threshold: 0.5
  reject_novelty: 1.0        # open set: a diver farther than this (cross-session radii) from all known is nobody known
  tick_rate: 20.0            # Hz of the control loop
  seed: 1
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

# The simulated water: three ANSUR II people the models have never seen,
# drawn and placed around the start from the seed.
simulator:
  bodies: ansur              # not the training set's people
  distance_min: 3.0          # m from the vehicle's start
  distance_max: 6.0          # all within sight of each other (visibility 12 m)
  depth: 2.5                 # m, the vehicle's and the divers'
  camera: 1080p

states:
  INIT:
    class: Init
    params: {arm: true, mode: ALT_HOLD}
    transitions: {ready: FIND_DIVER}

  FIND_DIVER:                        # SEARCH → APPROACH → DATA_COLLECTION
    mission: find_diver.yaml
    transitions:
      collected: IDENTIFICATION      # F poses, models ready: identify the diver
      next_diver: ANGLE_YAW          # F poses of this diver kept; more divers to meet
      all_collected: MODEL_TRAINING  # F poses of all X divers: train
      unusable: ANGLE_YAW            # no usable pose in time: next diver
      not_found: CONCLUSION          # nobody (left) to find

  MODEL_TRAINING:
    class: ModelTraining
    transitions: {trained: INIT}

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
