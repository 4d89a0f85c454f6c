"""The paper's acquisition sequence over the two drivers, with an append-only line record.

home → first angle → for each line: move, wait for the ACK and encoder report, read one scan (30 01), stamp
it with the encoder angle and the time → next angle. :class:`TiltingScanner` is a
:class:`~terrain_rl.rangeimage.RangeSource`: it returns the same :class:`RangeImage` as the simulator.

Every line is appended to a record file and fsync'd the moment it arrives, so an interrupted scan keeps every
captured line; :func:`load_partial` reads such a file (missing lines are ``Reason.MISSING``) and
``scan(plan, resume=True)`` continues it.

Record file: the 8-byte magic ``TRLLINE1``, a little-endian uint32 header length and a JSON header (plan,
beam angles, mount, start time); then one record per line: ``LN``, uint8 pass, uint16 line, float64 tilt (rad),
float64 time (s since the scan started), uint16 N, N float64 ranges (m, NaN), N uint8 reasons, and a uint32
CRC-32 of everything in the record before it. A torn last record (power loss mid-write) is ignored when
reading; a resume first truncates the file to its last intact record (a warning says how many bytes went), so
that the lines it appends can be read back.
"""

from __future__ import annotations

import json
import os
import struct
import sys
import time
import warnings
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DeviceError, FileFormatError, InputError
from ..rangeimage import Mount, RangeImage, Reason, ScanPlan, interlace
from .lms2xx import LMS2xx, LMSTimeouts
from .lms2xx_protocol import frame_bytes, transmit_time_s
from .tilt import TiltTimeouts, TiltUnit

RECORD_MAGIC = b"TRLLINE1"
RECORD_FILE = "scan.lines"
_LINE_HEAD = struct.Struct("<2sBHddH")


def modelled_scan_time(plan: ScanPlan, baud: int = 38400, *, tilt_speed_deg_s: float = 75.0) -> dict:
    """Modelled duration of a stop-and-go scan, in seconds.

    ``mirror_s`` is the paper's bound (13.32 ms per turn, 1/2/4 turns per line at 1°/0.5°/0.25°): 1.2 s for 90
    lines at 1°, 4.8 s at 0.25°. ``transmit_s`` adds the request, ACK and B0 frame at ``baud``; ``motion_s``
    the tilt travel at ``tilt_speed_deg_s``. ``total_s`` is their sum (each line waits for all three).
    """
    passes = 2 if plan.interlaced else 1
    lines = int(plan.lines) * passes
    beams = plan.beam_angles_deg().size
    mirror = lines * plan.line_period_s
    per_line_bytes = 8 + 1 + frame_bytes(beams)
    transmit = lines * transmit_time_s(per_line_bytes, baud)
    travel = passes * abs(plan.tilt_end_deg - plan.tilt_start_deg)
    motion = travel / tilt_speed_deg_s
    return {"lines": lines, "beams": int(beams), "baud": int(baud), "mirror_s": mirror, "transmit_s": transmit,
            "motion_s": motion, "total_s": mirror + transmit + motion}


class LineRecorder:
    """Append-only, fsync'd record of captured lines."""

    def __init__(self, path, header: dict, *, append: bool = False):
        self.path = Path(path)
        self.header = header
        if append:
            self._file = open(self.path, "ab")  # noqa: SIM115 - held open for the scan's duration
        else:
            self._file = open(self.path, "wb")  # noqa: SIM115
            blob = json.dumps(header).encode()
            self._file.write(RECORD_MAGIC + struct.pack("<I", len(blob)) + blob)
            self._sync()

    def _sync(self) -> None:
        self._file.flush()
        os.fsync(self._file.fileno())

    def append(self, pass_index: int, line: int, tilt_rad: float, timestamp: float, ranges, reasons) -> None:
        ranges = np.asarray(ranges, dtype="<f8")
        reasons = np.asarray(reasons, dtype=np.uint8)
        body = _LINE_HEAD.pack(b"LN", pass_index, line, tilt_rad, timestamp, ranges.size) + ranges.tobytes() \
            + reasons.tobytes()
        self._file.write(body + struct.pack("<I", zlib.crc32(body)))
        self._sync()

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


class ScanInterrupted(KeyboardInterrupt):
    """Ctrl-C during a scan; its message says how many lines the record keeps and how to resume."""


@dataclass(frozen=True)
class RecordContents:
    """What a line record holds: its header, its intact line records, and how many of the file's bytes they
    cover (the rest is a torn or corrupt tail)."""

    header: dict
    records: list[tuple]
    intact_bytes: int
    file_bytes: int

    @property
    def torn_bytes(self) -> int:
        return self.file_bytes - self.intact_bytes


def read_record(path) -> tuple[dict, list[tuple]]:
    """The header and the intact line records ``(pass, line, tilt, time, ranges, reasons)`` of a record file."""
    contents = inspect_record(path)
    return contents.header, contents.records


def check_record_target(path, *, resume: bool, overwrite: bool) -> None:
    """Refuse to start a new record over an existing one unless ``overwrite``: its lines would be lost."""
    path = Path(path)
    if resume or overwrite or not path.exists():
        return
    try:
        held = f"{len(read_record(path)[1])} captured lines"
    except FileFormatError:
        held = "an unreadable record"
    raise InputError(f"{path} already holds a line record ({held}); continue it with --resume (resume=True), "
                     "or replace it with --overwrite (overwrite=True)")


def truncate_torn_tail(path, contents: RecordContents | None = None) -> int:
    """Cut a record file back to its last intact line record; returns the bytes dropped (0 if none).
    ``contents``: the file as :func:`inspect_record` has just read it (read here if None)."""
    contents = inspect_record(path) if contents is None else contents
    if contents.torn_bytes:
        with open(path, "r+b") as handle:
            handle.truncate(contents.intact_bytes)
            handle.flush()
            os.fsync(handle.fileno())
    return contents.torn_bytes


def prepare_resume(path, plan: ScanPlan) -> tuple[dict, list[tuple], int]:
    """Make a record ready to be appended to: check it records ``plan``, cut off a torn tail (with a warning).

    Returns its header, its intact line records and the bytes dropped. A record whose header cannot be read
    cannot be resumed (:class:`FileFormatError`).
    """
    path = Path(path)
    try:
        contents = inspect_record(path)
    except FileFormatError as exc:
        raise FileFormatError(f"{exc}; it cannot be resumed: start a new record with --overwrite "
                              "(overwrite=True)") from exc
    if contents.header.get("plan") != plan.to_dict():
        raise InputError(f"{path} records a different scan plan ({contents.header.get('plan')}); resume with the "
                         "same plan or start a new record with --overwrite")
    dropped = truncate_torn_tail(path, contents)
    if dropped:
        warnings.warn(f"{path}: dropped {dropped} bytes after the last intact line (a torn write); "
                      f"{len(contents.records)} lines kept, the rest are scanned again", stacklevel=3)
    return contents.header, contents.records, dropped


def inspect_record(path) -> RecordContents:
    """Read a record file: its header, its intact line records, and where they end."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise FileFormatError(f"{path}: no such line record") from exc
    if len(data) < 12 or data[:8] != RECORD_MAGIC:
        raise FileFormatError(f"{path}: not a terrain_rl line record (no {RECORD_MAGIC.decode()} magic)")
    (size,) = struct.unpack_from("<I", data, 8)
    try:
        header = json.loads(data[12:12 + size])
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{path}: corrupt line-record header ({exc})") from exc
    offset = 12 + size
    records = []
    while offset + _LINE_HEAD.size <= len(data):
        magic, pass_index, line, tilt, stamp, n = _LINE_HEAD.unpack_from(data, offset)
        end = offset + _LINE_HEAD.size + 9 * n
        if magic != b"LN" or end + 4 > len(data):
            break  # a torn final record
        body = data[offset:end]
        if zlib.crc32(body) != struct.unpack_from("<I", data, end)[0]:
            break
        start = offset + _LINE_HEAD.size
        ranges = np.frombuffer(data, dtype="<f8", count=n, offset=start).astype(np.float64)
        reasons = np.frombuffer(data, dtype=np.uint8, count=n, offset=start + 8 * n).copy()
        records.append((pass_index, line, tilt, stamp, ranges, reasons))
        offset = end + 4
    return RecordContents(header, records, min(offset, len(data)), len(data))


def load_partial(path) -> RangeImage:
    """The range image of a (possibly interrupted) record; lines never captured are ``Reason.MISSING``."""
    header, records = read_record(path)
    plan = ScanPlan(**header["plan"])
    beams = np.asarray(header["beam_angles"], dtype=np.float64)
    mount = Mount.from_dict(header["mount"])
    passes = 2 if plan.interlaced else 1
    images = []
    for p in range(passes):
        lines = int(plan.lines)
        ranges = np.full((lines, beams.size), np.nan)
        reasons = np.full((lines, beams.size), Reason.MISSING, dtype=np.uint8)
        tilt = np.deg2rad(plan.tilt_angles_deg(second_pass=p == 1))
        stamps = np.full(lines, np.nan)
        captured = 0
        for pass_index, line, t, stamp, r, why in records:
            if pass_index != p or not 0 <= line < lines or r.size != beams.size:
                continue
            ranges[line], reasons[line], tilt[line], stamps[line] = r, why, t, stamp
            captured += 1
        meta = {"source": header.get("source", "lms200+tilt"), "pass": p, "lines_captured": captured,
                "lines_missing": lines - captured, "record": str(path), "plan": header["plan"]}
        images.append(RangeImage(ranges, reasons, beams, tilt, stamps, mount=mount, meta=meta))
    if passes == 1:
        return images[0]
    image = interlace(images[0], images[1])
    image.meta.update({"source": header.get("source", "lms200+tilt"), "record": str(path), "plan": header["plan"],
                       "lines_captured": sum(i.meta["lines_captured"] for i in images),
                       "lines_missing": sum(i.meta["lines_missing"] for i in images)})
    return image


@dataclass(frozen=True)
class ScanLine:
    """One line of a tilting scan as it arrives: its pass and index, the tilt the unit reported (radians), the
    time since the scan began (s), and the LMS200's ranges (metres, NaN where not OK) with their reasons."""

    pass_index: int
    line: int
    tilt_rad: float
    timestamp: float
    ranges: np.ndarray
    reasons: np.ndarray


class TiltingScanner:
    """The LMS200 on the tilt unit as a :class:`~terrain_rl.rangeimage.RangeSource`.

    Args:
        lidar, tilt: the two drivers (opened here if needed).
        mount: the scanner's mount geometry, stored in the image.
        lms_baud: the line rate to run the LMS at (38400 on RS-232; 500000 needs RS-422).
        record_dir / record_path: where the line record goes (``record_dir/scan.lines`` by default).
        progress: show a tqdm bar on stderr.
    """

    def __init__(self, lidar: LMS2xx, tilt: TiltUnit, *, mount: Mount | None = None, lms_baud: int = 38400,
                 record_dir=None, record_path=None, progress: bool = False):
        self.lidar = lidar
        self.tilt = tilt
        self.mount = mount or Mount()
        self.lms_baud = int(lms_baud)
        if record_path is None:
            record_path = Path(record_dir if record_dir is not None else ".") / RECORD_FILE
        self.record_path = Path(record_path)
        self.progress = progress
        self._configured: tuple | None = None

    @classmethod
    def open(cls, lms_port: str, tilt_port: str, *, lms_timeouts: LMSTimeouts | None = None,
             tilt_timeouts: TiltTimeouts | None = None, tilt_baud: int = 19200, **kwargs) -> TiltingScanner:
        return cls(LMS2xx(lms_port, timeouts=lms_timeouts), TiltUnit(tilt_port, baud=tilt_baud,
                                                                     timeouts=tilt_timeouts), **kwargs)

    def __enter__(self) -> TiltingScanner:
        self.lidar.open()
        self.tilt.open()
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.lidar.close()
        finally:
            self.tilt.close()

    def _header(self, plan: ScanPlan) -> dict:
        return {"plan": plan.to_dict(), "beam_angles": np.deg2rad(plan.beam_angles_deg()).tolist(),
                "mount": self.mount.to_dict(), "source": "lms200+tilt", "started": time.time(),
                "lms_port": self.lidar.port_url, "tilt_port": self.tilt.port_url}

    def scan(self, plan: ScanPlan | None = None, *, resume: bool = False, overwrite: bool = False,
             on_line: Callable[[ScanLine], None] | None = None) -> RangeImage:
        """Acquire ``plan`` (the paper's default if None) and return the range image.

        A record file that already exists is continued with ``resume`` (after cutting off a torn tail, with a
        warning naming the bytes dropped) or replaced with ``overwrite``; without either it is refused
        (:class:`InputError`), so no captured line is lost to a forgotten flag.

        ``on_line``, if given, is called with each :class:`ScanLine` as soon as it is in the record (lines a
        resumed scan finds there already are not replayed), e.g. to fuse it into a world map while the tilt unit
        moves on. An exception it raises stops the scan; the lines recorded so far stay in the record.
        """
        plan = plan or ScanPlan.paper_default()
        if not isinstance(plan, ScanPlan):
            raise InputError(f"scan needs a ScanPlan, got {type(plan).__name__}")
        beams = plan.beam_angles_deg().size
        check_record_target(self.record_path, resume=resume, overwrite=overwrite)
        done: set[tuple[int, int]] = set()
        offset = 0.0
        dropped = 0
        if resume and self.record_path.exists():
            header, records, dropped = prepare_resume(self.record_path, plan)
            done = {(r[0], r[1]) for r in records}
            offset = max((r[3] for r in records), default=0.0)
            header_for = header
            append = True
        else:
            header_for = self._header(plan)
            append = False
        passes = [plan.tilt_angles_deg()] + ([plan.tilt_angles_deg(second_pass=True)] if plan.interlaced else [])
        total = sum(len(p) for p in passes)
        from tqdm import tqdm

        started = time.monotonic()
        with LineRecorder(self.record_path, header_for, append=append) as recorder, \
                tqdm(total=total, initial=len(done), unit="line", file=sys.stderr, disable=not self.progress,
                     desc="scan", leave=False) as bar:
            captured = len(done)
            step = "initialise"
            try:
                self._configure(plan)
                step = "home the tilt unit"
                self.tilt.home()
                for p, angles in enumerate(passes):
                    for i, angle in enumerate(angles):
                        if (p, i) in done:
                            continue
                        step = f"line {i + 1}/{len(angles)} of pass {p + 1}"
                        reading = self.tilt.move_to(float(angle))
                        scan = self.lidar.read_scan()
                        if len(scan) != beams or scan.units != plan.units:
                            raise DeviceError(f"{self.lidar.name} on {self.lidar.port_url}: {step}: got {len(scan)} "
                                              f"values in {scan.units}, expected {beams} in {plan.units}")
                        stamp = offset + scan.received_at - started
                        tilt_rad = float(np.deg2rad(reading.angle_deg))
                        recorder.append(p, i, tilt_rad, stamp, scan.ranges, scan.reasons)
                        captured += 1
                        if on_line is not None:
                            on_line(ScanLine(p, i, tilt_rad, stamp, scan.ranges, scan.reasons))
                        bar.update(1)
            except DeviceError as exc:
                message = (f"{exc} [during {step}]; {captured} of {total} lines are saved in {self.record_path} "
                           "(resume with the same plan and resume=True / --resume, or load_partial())")
                raise type(exc)(message) from exc
            except KeyboardInterrupt as exc:
                raise ScanInterrupted(f"{captured} of {total} lines are saved in {self.record_path}; resume with "
                                      "the same command and --resume (resume=True)") from exc
        measured = time.monotonic() - started
        image = load_partial(self.record_path)
        image.meta.update({
            "lms_type": self.lidar.type_string, "lms_baud": self.lidar.baud, "units": plan.units,
            "lms_stats": dict(self.lidar.stats), "tilt_stats": dict(self.tilt.stats),
            "timing": {"measured_s": measured, "modelled": modelled_scan_time(plan, self.lidar.baud)},
            "record_bytes_dropped": dropped,
        })
        return image

    def _configure(self, plan: ScanPlan) -> None:
        wanted = (plan.fov_deg, plan.resolution_deg, plan.units, self.lms_baud)
        if self._configured == wanted:
            return
        self.lidar.initialise(baud=self.lms_baud, fov_deg=plan.fov_deg, resolution_deg=plan.resolution_deg,
                              units=plan.units)
        self._configured = wanted
