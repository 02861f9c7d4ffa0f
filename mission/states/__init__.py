"""The eight states of the paper's diver-identification framework (§III-B), and SURFACE.

One module per state. A mission YAML names a built-in class by its short
name (``class: Search``, registered by :func:`mission.builtins.register_builtins`)
or any other :class:`~mission.states.base.State` subclass by import path
(``class: mypkg.states:Hover``). States never name each other: each raises
outcomes and the YAML maps them to the next state.
"""
