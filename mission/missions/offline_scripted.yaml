# The offline mission against the scripted test world (mission/scripted.py): a
# kinematic vehicle and divers given by bearing and distance, with synthetic
# ADRs — no simulator, no models; what tests/mission/ runs. The simulated
# mission is offline.yaml.
#
# Offline framework (paper §III-B-1): the models are trained before the
# mission and the target is pre-assigned. The robot searches, approaches the
# first diver it sees, collects F filtered poses, identifies the diver and
# either concludes or yaws away to the next diver — until every diver of the
# scene has been checked.
#
#   diverid validate mission/missions/offline.yaml
#   diverid graph    mission/missions/offline.yaml
#   diverid run      mission/missions/offline.yaml --set parameters.target=diver_C
#
# Copy this file and edit the parameters to make your own mission.
version: 1
mission: offline-three-divers
framework: offline
description: Find diver_B among three divers with the pre-trained All_NN_SVM models.

parameters:
  F: 50                      # filtered poses (45 ADRs each) per diver
  approach_distance: 2.0     # m kept from the diver while collecting
  approach_tolerance: 0.3    # m
  hold_time: 2.0             # s the distance must be held before collecting
  divers: 3                  # divers in the scene (known a priori)
  target: diver_B            # the models' label of the diver to find
  model: All_NN_SVM
  models_dir: ../../models   # relative to this file
  reject_threshold: 0.5
  tick_rate: 20.0            # Hz
  seed: 7

vehicle:
  driver: scripted           # mavlink for ArduSub (a BlueROV2 or the simulator)
  connection: udpin:0.0.0.0:14550
  gcs_system_id: 255
  control_rate: 20.0
  link_timeout: 3.0

perception:
  backend: scripted          # sim | mediapipe | onnx | scripted
  camera: sim
  camera_rate: 15.0
  drp_stale_after: 1.0

control:
  surge: {kp: 0.4, ki: 0.0, kd: 0.0, limit: 0.5}   # on distance error (m)
  yaw:   {kp: 1.0, ki: 0.0, kd: 0.1, limit: 0.5}   # on bearing (rad)
  heave: {kp: 0.8, ki: 0.0, kd: 0.0, limit: 0.4}   # on elevation (rad)
  search: {pattern: spin, yaw_rate: 0.3}
  angle_yaw: {angle_deg: 60, yaw_rate: 0.4}

# The scripted world (only the scripted driver and backend read it).
world:
  divers:
    - {label: diver_A, bearing_deg: 30, distance: 6.0}
    - {label: diver_B, bearing_deg: 150, distance: 7.0}
    - {label: diver_C, bearing_deg: 260, distance: 6.5}

# A new target can also be given during the mission, e.g.:
# events:
#   - {at: 30.0, set: {target: diver_C}}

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
      unusable: FIND_DIVER           # no usable pose in time: search again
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
