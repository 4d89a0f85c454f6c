"""Byte-exact emulators of the LMS200 and the tilt unit on real pseudo-terminals.

- :mod:`.pty_device`: the pty plumbing (:class:`PtyDevice`) and fault injection (:class:`Fault`, :data:`FAULT_KINDS`);
- :mod:`.lms200`: :class:`LMS200Emulator` and :func:`quantise` (ranges → B0 value words);
- :mod:`.tilt_unit`: :class:`TiltEmulator`;
- :mod:`.scene`: the world the LMS200 emulator measures, filled by the caller: the :class:`Scene` protocol
  (the range along a ray) and :class:`FlatGround`;
- :mod:`.scan`: :func:`emulated_scan`, both emulators behind the real drivers in one call.

See ``docs/drivers.md`` for the fault matrix.
"""

from .lms200 import LMS200Emulator, quantise
from .pty_device import FAULT_KINDS, Fault, PtyDevice
from .scan import emulated_scan
from .scene import FlatGround, Scene
from .tilt_unit import TiltEmulator

__all__ = ["FAULT_KINDS", "Fault", "FlatGround", "LMS200Emulator", "PtyDevice", "Scene", "TiltEmulator",
           "emulated_scan", "quantise"]
