"""The line record loses nothing: a resume after a torn write keeps every line it appends, a new scan never
overwrites a record by accident, and Ctrl-C says what was saved."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from terrain_rl.cli import main
from terrain_rl.drivers.acquisition import (
    LineRecorder,
    ScanInterrupted,
    inspect_record,
    prepare_resume,
    read_record,
)
from terrain_rl.drivers.emulate import FlatGround, emulated_scan
from terrain_rl.errors import FileFormatError, InputError
from terrain_rl.rangeimage import Mount, ScanPlan

PLAN = ScanPlan(lines=4, tilt_start_deg=-40, tilt_end_deg=-10)
BEAMS = PLAN.beam_angles_deg().size
# One line record: "LN" (2 bytes), pass (1), line (2), tilt (8), time (8), N (2), N ranges, N reasons, CRC-32 (4).
RECORD_BYTES = 23 + 9 * BEAMS + 4


def _line(i):
    return 0, i, np.deg2rad(-40 + 10 * i), 0.1 * i, np.full(BEAMS, 1.0 + i), np.full(BEAMS, i % 2, np.uint8)


def _full_record(path):
    header = {"plan": PLAN.to_dict(), "beam_angles": np.deg2rad(PLAN.beam_angles_deg()).tolist(),
              "mount": Mount().to_dict()}
    with LineRecorder(path, header) as recorder:
        for i in range(4):
            recorder.append(*_line(i))
    return path.read_bytes()


def test_a_record_cut_at_any_byte_of_its_last_two_lines_resumes_without_losing_a_line(tmp_path):
    path = tmp_path / "scan.lines"
    full = _full_record(path)
    first_line_at = len(full) - 4 * RECORD_BYTES
    line_ends = [first_line_at + k * RECORD_BYTES for k in range(5)]
    for cut in range(line_ends[2], len(full)):
        path.write_bytes(full[:cut])
        kept = max(k for k in range(5) if line_ends[k] <= cut)  # lines wholly before the cut
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _, records, dropped = prepare_resume(path, PLAN)
        assert [r[1] for r in records] == list(range(kept))
        assert dropped == cut - line_ends[kept]
        assert path.stat().st_size == line_ends[kept]
        assert len(caught) == (1 if dropped else 0)
        if dropped:
            assert f"dropped {dropped} bytes" in str(caught[0].message)
        # The resumed scan appends the lines it re-scans; every one of them reads back.
        with LineRecorder(path, {}, append=True) as recorder:
            for i in range(kept, 4):
                recorder.append(*_line(i))
        contents = inspect_record(path)
        assert contents.torn_bytes == 0, cut
        assert [r[1] for r in contents.records] == [0, 1, 2, 3]
        for i, record in enumerate(contents.records):
            np.testing.assert_array_equal(record[4], 1.0 + i)
    assert path.read_bytes() == full


def test_a_record_whose_header_is_torn_cannot_be_resumed_and_says_how_to_start_again(tmp_path):
    path = tmp_path / "scan.lines"
    full = _full_record(path)
    path.write_bytes(full[:20])
    with pytest.raises(FileFormatError, match="cannot be resumed.*--overwrite"):
        prepare_resume(path, PLAN)
    assert path.read_bytes() == full[:20]  # nothing cut from a file that cannot be read


def test_a_new_scan_refuses_an_existing_record_and_overwrite_replaces_it(tmp_path):
    plan = ScanPlan(lines=3, tilt_start_deg=-30, tilt_end_deg=-10)
    emulated_scan(plan, FlatGround(), out_dir=tmp_path)
    record = tmp_path / "scan.lines"
    before = record.read_bytes()
    with pytest.raises(InputError, match=r"scan\.lines already holds a line record \(3 captured lines\).*--resume"):
        emulated_scan(plan, FlatGround(), out_dir=tmp_path)
    assert record.read_bytes() == before
    image = emulated_scan(plan, FlatGround(), out_dir=tmp_path, overwrite=True)
    assert image.meta["lines_captured"] == 3 and record.read_bytes() != before  # new time stamps


def test_ctrl_c_mid_scan_names_the_saved_lines_and_the_resume(tmp_path):
    plan = ScanPlan(lines=5, tilt_start_deg=-40, tilt_end_deg=-10)

    def stop_after_two(line):
        if line.line == 1:
            raise KeyboardInterrupt

    with pytest.raises(ScanInterrupted, match=r"2 of 5 lines are saved in .*scan\.lines; resume .*--resume"):
        emulated_scan(plan, FlatGround(), out_dir=tmp_path, on_line=stop_after_two)
    assert [r[1] for r in read_record(tmp_path / "scan.lines")[1]] == [0, 1]
    resumed = emulated_scan(plan, FlatGround(), out_dir=tmp_path, resume=True)
    assert resumed.meta["lines_captured"] == 5


SCAN = ["scan", "--emulate", "--lines", "4", "--tilt-start", "-40", "--tilt-end", "-10", "--no-progress"]


def test_scan_command_refuses_an_existing_record_then_resumes_a_torn_one(tmp_path, capsys):
    out = tmp_path / "image.npz"
    assert main([*SCAN, "-o", str(out)]) == 0
    record = tmp_path / "image.npz.lines"
    intact = record.read_bytes()
    capsys.readouterr()

    assert main([*SCAN, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "image.npz.lines already holds a line record (4 captured lines)" in err[0]
    assert "--overwrite" in err[0] and record.read_bytes() == intact

    record.write_bytes(intact[:-100])  # power lost while the last line was written
    assert main([*SCAN, "-o", str(out), "--resume"]) == 0
    captured = capsys.readouterr()
    assert f"dropped {RECORD_BYTES - 100} bytes" in captured.err
    assert f"resumed after dropping {RECORD_BYTES - 100} bytes" in captured.out
    assert [r[1] for r in read_record(record)[1]] == [0, 1, 2, 3]
    assert main([*SCAN, "-o", str(out), "--overwrite"]) == 0
