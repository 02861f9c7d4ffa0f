"""The eight states of the paper's diver-identification framework (§III-B), and SURFACE.

One module per state. A mission YAML names a built-in class by its short
name (``class: Search``) or any other :class:`~mission.states.base.State`
subclass by import path (``class: mypkg.states:Hover``). States never name
each other: each raises outcomes and the YAML maps them to the next state.
"""

#: Built-in short names → import paths (imported only when a mission uses them).
BUILTIN_STATES = {
    "Init": "mission.states.init:InitState",
    "Search": "mission.states.search:SearchState",
    "Approach": "mission.states.approach:ApproachState",
    "DataCollection": "mission.states.data_collection:DataCollectionState",
    "AngleYaw": "mission.states.angle_yaw:AngleYawState",
    "ModelTraining": "mission.states.model_training:ModelTrainingState",
    "Identification": "mission.states.identification:IdentificationState",
    "Surface": "mission.states.surface:SurfaceState",
    "Conclusion": "mission.states.conclusion:ConclusionState",
}
