"""MAVLink 2 message signing keys, as ArduPilot uses them.

A signing key is 32 bytes shared by the vehicle and its ground station. Once a
vehicle has one (ArduSub: ``SETUP_SIGNING`` from the GCS, stored on the
board), it signs what it sends and accepts only packets signed with that key
(a SHA-256 of key, packet and a 48-bit timestamp, 6 bytes at the end),
except RADIO_STATUS / RADIO from a telemetry radio (ArduPilot
``GCS_Signing.cpp``, ``accept_unsigned_callback``).

Here a key is written as 64 hexadecimal digits, or as the path of a file that
holds either those 64 digits (one line; surrounding white space ignored) or
the 32 raw bytes. This module has no pymavlink import, so the mission loader
can check keys without loading the MAVLink stack.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

KEY_BYTES = 32
HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")
UNSIGNED_ACCEPTED = (109, 166)
"""Message ids accepted unsigned once signing is on: RADIO_STATUS and RADIO
(reports of a telemetry radio, which cannot sign), as ArduPilot does."""


def accept_unsigned(_mav, msg_id: int) -> bool:
    """pymavlink ``allow_unsigned_callback``: ArduPilot's rule (see :data:`UNSIGNED_ACCEPTED`)."""
    return msg_id in UNSIGNED_ACCEPTED


def sign_connection(conn, signing_key, owner: str) -> bool:
    """Turn MAVLink 2 signing on for a pymavlink connection, as ArduPilot does once it has a key.

    Everything ``conn`` sends is signed and only signed packets (or those
    :func:`accept_unsigned` lets through) are read. ``signing_key=None``
    leaves the connection unsigned.

    Returns:
        Whether signing is on.

    Raises:
        ValueError: a bad key, named as ``owner``'s (``conn`` is closed first).
    """
    if signing_key is None:
        return False
    try:
        key = read_signing_key(signing_key)
    except ValueError as exc:
        conn.close()
        raise ValueError(f"{owner} signing_key: found {exc}") from None
    conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=accept_unsigned)
    return True


def read_signing_key(value: str | bytes, base_dir: str | os.PathLike | None = None) -> bytes:
    """The 32-byte key that ``value`` gives: 64 hex digits, 32 bytes, or a key file's path.

    Args:
        value: the key (``bytes`` of length 32, or 64 hex digits) or the path
            of a file holding one.
        base_dir: relative paths are relative to this directory (a
            mission's folder); default: the working directory.

    Raises:
        ValueError: saying what was found and what was expected.
    """
    if isinstance(value, (bytes, bytearray)):
        if len(value) != KEY_BYTES:
            raise ValueError(f"a key of {len(value)} bytes, expected {KEY_BYTES} bytes")
        return bytes(value)
    if not isinstance(value, str) or not value:
        raise ValueError(f"{value!r}, expected 64 hex digits or the path of a key file")
    if HEX_KEY.fullmatch(value):
        return bytes.fromhex(value)
    if re.fullmatch(r"[0-9a-fA-F]+", value) and len(value) >= 16:
        raise ValueError(f"{len(value)} hex digits, expected 64 (a {KEY_BYTES}-byte key) or the path "
                         "of a key file")
    if "\x00" in value:
        raise ValueError("a path with a NUL character, expected 64 hex digits or the path of a key file")
    path = Path(value).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ValueError(f"{value!r}, which does not exist, expected 64 hex digits or the path of a "
                         "key file") from None
    except OSError as exc:
        raise ValueError(f"{value!r}, which cannot be read ({exc.strerror or exc}), expected a key "
                         "file") from None
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"{value!r}, which is not a regular file, expected a key file")
    if info.st_size > 1024:
        raise ValueError(f"{value!r}, a file of {info.st_size} bytes, expected a key file (64 hex "
                         f"digits or {KEY_BYTES} bytes)")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"{value!r}, which cannot be read ({exc.strerror or exc}), expected a key "
                         "file") from None
    text = data.strip()
    if HEX_KEY.fullmatch(text.decode("ascii", "replace")):
        return bytes.fromhex(text.decode("ascii"))
    if len(data) == KEY_BYTES:
        return data
    raise ValueError(f"{value!r}, a file of {len(data)} bytes that is not a key, expected 64 hex digits "
                     f"or {KEY_BYTES} raw bytes")
