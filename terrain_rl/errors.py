"""Error types shared by every subpackage.

Every error a user can cause derives from :class:`TerrainRLError`, so the command line can print it as one
clear line. Input errors are also ``ValueError``s, so ordinary ``except ValueError`` code keeps working.
"""

from __future__ import annotations


class TerrainRLError(Exception):
    """Base class of every error terrain_rl raises on purpose."""


class InputError(TerrainRLError, ValueError):
    """The caller passed data or parameters that cannot be used; the message says what to change."""


class FileFormatError(InputError):
    """A file is missing, unreadable or in a format terrain_rl does not read."""


class DeviceError(TerrainRLError, OSError):
    """A device (LIDAR, tilt unit, emulator) misbehaved; the message names the device and the step."""


class DeviceTimeout(DeviceError, TimeoutError):
    """A device did not answer within its timeout."""
