"""The tilt-unit emulator: the device side of the framed protocol of ``docs/tilt-protocol.md``."""

from __future__ import annotations

import struct
import time

import numpy as np

from ...errors import InputError
from .. import tilt as T
from .pty_device import PtyDevice


class TiltEmulator(PtyDevice):
    """The tilt controller: homing, PD moves at ``speed_deg_s`` (18–75 °/s), position updates every
    ``update_s``, ARRIVED within ``threshold_counts``, then the unrequested encoder report.

    The stopping error of the PD loop is drawn from the seed (uniform within ± ``threshold_counts`` / 2), so
    the encoder-reported angle differs slightly from the commanded one, as on the real unit."""

    name = "tilt"

    def __init__(self, *, baud: int = 19200, speed_deg_s: float = 60.0, update_s: float = 0.02,
                 threshold_counts: int = 8, drive: T.TiltDrive | None = None, realtime: bool = False, seed: int = 0,
                 start_deg: float = 0.0):
        if not 18.0 <= speed_deg_s <= 75.0:
            raise InputError(f"the tilt unit moves at 18–75 °/s, not {speed_deg_s:g}")
        super().__init__(baud=baud, realtime=realtime, seed=seed)
        self.drive = drive or T.TiltDrive()
        self.speed_deg_s = float(speed_deg_s)
        self.update_s = float(update_s)
        self.threshold_counts = int(threshold_counts)
        self.counts = self.drive.deg_to_counts(start_deg)
        self.state = T.STATE_IDLE
        self.moves = 0
        #: The motion model's record of the latest move: (seconds since the move began, counts) of every
        #: position update sent, and the second its ARRIVED was sent (None until then). The seconds are the
        #: emulator's clock in realtime, the simulated time of the update otherwise.
        self.position_log: list[tuple[float, int]] = []
        self.arrival_s: float | None = None
        self._buffer = bytearray()
        self._motion: tuple | None = None  # (command, start_counts, final_counts, t0, duration, target, fault)

    @property
    def angle_rad(self) -> float:
        """The current angle exactly as the host computes it from the encoder report."""
        return float(np.deg2rad(self.drive.counts_to_deg(self.counts)))

    def _poll_interval(self) -> float:
        return self.update_s if self._motion is not None else 0.05

    def _frame(self, msg_type: int, payload: bytes) -> bytes:
        return T.build_frame(msg_type, payload)

    def _encoder_payload(self) -> bytes:
        deg = self.drive.counts_to_deg(self.counts)
        return struct.pack("<iHB", self.counts, self.drive.deg_to_axial(deg), self.state)

    def on_bytes(self, data: bytes) -> None:
        self._buffer.extend(data)
        while True:
            start = self._buffer.find(bytes([T.SYNC]))
            if start < 0:
                self._buffer.clear()
                break
            del self._buffer[:start]
            if len(self._buffer) < 2:
                break
            length = self._buffer[1]
            if length > T.MAX_PAYLOAD:
                del self._buffer[:1]
                continue
            if len(self._buffer) < length + 4:
                break
            frame = bytes(self._buffer[: length + 4])
            try:
                msg_type, payload = T.parse_frame(frame)
            except T.TiltProtocolError:
                del self._buffer[:1]
                self.write(self._frame(T.MSG_FAULT, struct.pack("<Bi", 0x01, self.counts)))
                continue
            del self._buffer[: length + 4]
            self._command(msg_type, payload)
        self._advance()

    def _command(self, msg_type: int, payload: bytes) -> None:
        if msg_type == T.CMD_QUERY:
            fault = self.take_fault(T.CMD_QUERY)
            if fault is not None and fault.kind == "silence":
                return
            self.send_reply(self._frame(T.MSG_ENCODER, self._encoder_payload()), fault)
            return
        if msg_type not in (T.CMD_HOME, T.CMD_MOVE):
            self.write(self._frame(T.MSG_FAULT, struct.pack("<Bi", 0x02, self.counts)))
            return
        target = 0 if msg_type == T.CMD_HOME else struct.unpack("<i", payload)[0]
        limit_lo = self.drive.deg_to_counts(-75.0) - self.threshold_counts
        limit_hi = self.drive.deg_to_counts(15.0) + self.threshold_counts
        if not limit_lo <= target <= limit_hi:
            self.write(self._frame(T.MSG_FAULT, struct.pack("<Bi", 0x03, self.counts)))
            return
        fault = self.take_fault(msg_type)
        if fault is not None and fault.kind == "vanish":
            self.vanish()
            return
        self.moves += 1
        half = self.threshold_counts // 2
        final = target + int(self.rng.integers(-half, half + 1))
        # The crossbar is a mechanical stop: settling never carries the scanner past the tilt limits.
        final = min(max(final, self.drive.deg_to_counts(-75.0)), self.drive.deg_to_counts(15.0))
        if fault is not None and fault.kind == "stall":
            final = self.counts + (target - self.counts) // 2  # the belt slips half way; no ACK ever comes
        distance = abs(self.drive.counts_to_deg(final - self.counts))
        self.state = T.STATE_MOVING
        self.position_log, self.arrival_s = [], None
        self._motion = (msg_type, self.counts, final, time.monotonic(), distance / self.speed_deg_s, target, fault)

    def _advance(self) -> None:
        """Move along the trajectory; in realtime by the clock, otherwise straight to the end."""
        if self._motion is None:
            return
        command, start, final, t0, duration, target, fault = self._motion
        if fault is not None and fault.kind == "fault":
            self._motion = None
            self.state = T.STATE_FAULT
            self.write(self._frame(T.MSG_FAULT, struct.pack("<Bi", fault.code & 0xFF, self.counts)))
            return
        if self.realtime:
            elapsed = time.monotonic() - t0
            frac = 1.0 if duration <= 0 else min(1.0, elapsed / duration)
            self.counts = int(round(start + (final - start) * frac))
            if frac < 1.0:
                self.position_log.append((elapsed, self.counts))
                self.write(self._frame(T.MSG_POSITION, struct.pack("<i", self.counts)))
                return
        else:
            elapsed = duration
            # A few intermediate updates, as the unit sends during motion, without the waiting.
            steps = max(1, min(4, int(np.ceil(duration / self.update_s))))
            for k in range(1, steps):
                counts = int(round(start + (final - start) * k / steps))
                self.position_log.append((duration * k / steps, counts))
                self.write(self._frame(T.MSG_POSITION, struct.pack("<i", counts)))
            self.counts = final
        if fault is not None and fault.kind == "stall":
            self._motion = (command, final, final, time.monotonic(), 0.0, target, fault)
            return  # stuck: answers queries (still moving), never acknowledges
        self._motion = None
        self.state = T.STATE_IDLE
        self.arrival_s = elapsed
        # The ACK and then the unrequested encoder report; reply faults (crc, drop, silence …) hit the ACK.
        if fault is not None and fault.kind == "silence":
            return
        self.send_reply(self._frame(T.MSG_ARRIVED, struct.pack("<Bi", command, target)), fault)
        self.write(self._frame(T.MSG_ENCODER, self._encoder_payload()))
