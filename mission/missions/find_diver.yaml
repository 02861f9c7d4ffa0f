# A sub-mission shared by the shipped missions (offline.yaml, online.yaml and
# their scripted twins): find a diver not checked yet, hold the distance and
# collect its F filtered poses (paper §III-B: SEARCH → APPROACH →
# DATA_COLLECTION). A mission uses it as one state and maps its outcomes:
#
#   FIND_DIVER:
#     mission: find_diver.yaml
#     params: {collection_timeout: 60}          # override a default below
#     transitions: {collected: IDENTIFICATION, unusable: ANGLE_YAW, not_found: CONCLUSION}
#
#   diverid graph mission/missions/offline.yaml  # draws it as a nested box
version: 1
description: Search for a diver not checked yet, approach it and collect F filtered poses.

parameters:
  search_timeout: 120        # s SEARCH may look for a diver not checked yet
  approach_timeout: 60       # s APPROACH may take to hold the distance
  collection_timeout: 60     # s DATA_COLLECTION may take: F usable poses, more while the identification is undecided
  extend_until: 50           # s in DATA_COLLECTION by which an undecided identification's extra poses must be in (below collection_timeout)

outcomes:
  - collected                # F poses of the diver and models ready: identify it
  - next_diver               # online, before training: this diver stored, more to meet
  - all_collected            # online, before training: every diver stored: train
  - unusable                 # the diver gave fewer than F usable poses in time
  - not_found                # SEARCH found nobody (left to check) in time

states:
  SEARCH:
    class: Search
    timeout: {after: "${search_timeout}", outcome: timeout}
    transitions: {found: APPROACH, timeout: not_found}

  APPROACH:
    class: Approach
    timeout: {after: "${approach_timeout}", outcome: timeout}
    transitions: {held: DATA_COLLECTION, lost: SEARCH, timeout: SEARCH}

  DATA_COLLECTION:
    class: DataCollection
    params: {extend_until: "${extend_until}"}
    timeout: {after: "${collection_timeout}", outcome: timeout}
    transitions:
      collected: collected
      next_diver: next_diver
      all_collected: all_collected
      lost: SEARCH
      timeout: unusable
