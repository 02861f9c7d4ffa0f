"""ArduSub's flight modes: the one table of their names and ``custom_mode`` numbers.

Standard library only, so that a mission file's ``mode:`` can be checked
against it without loading the MAVLink stack (:mod:`drivers.mavlink` flies
them; :mod:`mission.declarations` names them).
"""

from __future__ import annotations

#: ArduSub flight modes (``custom_mode`` numbers), from ArduSub/mode.h
#: ``Mode::Number``.
ARDUSUB_MODES: dict[str, int] = {
    "STABILIZE": 0,
    "ACRO": 1,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "CIRCLE": 7,
    "SURFACE": 9,
    "POSHOLD": 16,
    "MANUAL": 19,
    "MOTOR_DETECT": 20,
    "SURFTRAK": 21,
}
ARDUSUB_MODE_NAMES: dict[int, str] = {number: name for name, number in ARDUSUB_MODES.items()}
