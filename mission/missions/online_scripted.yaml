# The online mission against the scripted test world (mission/scripted.py): a
# kinematic vehicle and divers given by bearing and distance, with synthetic
# ADRs — no simulator, no models; what tests/mission/ runs. The simulated
# mission is online.yaml.
#
# Online framework (paper §III-B-2): no pre-trained classifiers. The robot
# collects F filtered poses from each of the X divers in the scene (yawing
# away between them), trains the online models on the F·X × 45 ADRs, gets a
# target (random, or given), and runs the offline logic with the new models
# from INIT.
#
#   diverid run mission/missions/online.yaml --set parameters.target=diver_A
version: 1
mission: online-three-divers
framework: online
description: Meet three divers, train the online models, then find a randomly assigned target.

parameters:
  F: 50
  approach_distance: 2.0
  approach_tolerance: 0.3
  hold_time: 2.0
  divers: 3
  target: random             # or diver_A, diver_B, ... in the order the robot meets them
  model: All_NN_SVM          # classifier trained online on the pre-trained embedding
  models_dir: ../../models
  reject_threshold: 0.5
  tick_rate: 20.0
  seed: 7

vehicle:
  driver: scripted
  connection: udpin:0.0.0.0:14550
  gcs_system_id: 255
  control_rate: 20.0
  link_timeout: 3.0

perception:
  backend: scripted
  camera: sim
  camera_rate: 15.0
  drp_stale_after: 1.0

control:
  surge: {kp: 0.4, ki: 0.0, kd: 0.0, limit: 0.5}
  yaw:   {kp: 1.0, ki: 0.0, kd: 0.1, limit: 0.5}
  heave: {kp: 0.8, ki: 0.0, kd: 0.0, limit: 0.4}
  search: {pattern: spin, yaw_rate: 0.3}
  angle_yaw: {angle_deg: 60, yaw_rate: 0.4}

world:
  divers:
    - {label: diver_1, bearing_deg: 30, distance: 6.0}
    - {label: diver_2, bearing_deg: 150, distance: 7.0}
    - {label: diver_3, bearing_deg: 260, distance: 6.5}

states:
  INIT:
    class: Init
    params: {arm: true, mode: ALT_HOLD}
    transitions: {ready: FIND_DIVER}

  FIND_DIVER:                        # SEARCH → APPROACH → DATA_COLLECTION
    mission: find_diver.yaml
    params: {collection_timeout: 60}
    transitions:
      collected: IDENTIFICATION      # F poses, models ready: identify the diver
      next_diver: ANGLE_YAW
      all_collected: MODEL_TRAINING
      unusable: FIND_DIVER           # no usable pose in time: search again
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
    timeout: {after: 20, outcome: done}
    transitions: {done: FIND_DIVER}

  CONCLUSION:
    class: Conclusion
    params: {disarm: true}
