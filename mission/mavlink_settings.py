"""The MAVLink driver's own keys under ``vehicle:``.

The ``mavlink`` vehicle driver declares them here and registers them with it
(:meth:`mission.catalog.Catalog.add_vehicle`, ``config=``); the loader asks
the catalog for every driver's keys, so a new driver adds its own the same
way. This module imports no MAVLink stack: reading a mission does not.
"""

from __future__ import annotations

from dataclasses import dataclass

from .fields import Int, Nullable, PathStr, Str, param


@dataclass(frozen=True)
class MavlinkSettings:
    """Where the vehicle's MAVLink is, who we are on it, and how it is signed."""

    connection: str = param(Str(what="a pymavlink connection string"), "udpin:0.0.0.0:14550",
                            "Where the vehicle's MAVLink is: udpin:/udpout:/tcp:/serial device.")
    gcs_system_id: int = param(Int(1, 255), 255,
                               "Our MAVLink system id; ArduSub accepts pilot input only from "
                               "its GCS id.")
    signing_key: str | None = param(
        Nullable(PathStr(what="a 32-byte MAVLink signing key: 64 hex digits or a key file's path")), None,
        "MAVLink 2 message signing: the vehicle's 32-byte key, as 64 hex digits or the path of a "
        "file holding them (or the 32 raw bytes; relative to this file). Every packet is then "
        "signed and only packets signed with it are read; the simulator signs and accepts only "
        "signed packets too, as ArduSub does once signing is set up. null (default): unsigned.")
