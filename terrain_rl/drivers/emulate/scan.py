"""One call: a whole scan through the real drivers and the acquisition sequence against both emulators.

The caller brings the world as a :class:`~terrain_rl.drivers.emulate.scene.Scene`: the simulator's
``SimulatedLidar`` for a preset terrain, or :class:`~terrain_rl.drivers.emulate.scene.FlatGround`.
"""

from __future__ import annotations

import copy
import tempfile
from pathlib import Path

import numpy as np

from ...rangeimage import Mount, RangeImage, ScanPlan, sensor_rays
from .lms200 import LMS200Emulator
from .pty_device import Fault
from .scene import Scene
from .tilt_unit import TiltEmulator


def emulated_scan(plan: ScanPlan | None, scene: Scene, seed: int = 0, *, realtime: bool = False,
                  out_dir=None, progress: bool = False, mount: Mount | None = None, lms_baud: int = 38400,
                  lms_faults=(), tilt_faults=(), resume: bool = False, lms_timeouts=None, tilt_timeouts=None,
                  record_path=None, on_line=None, overwrite: bool = False) -> RangeImage:
    """Run the real drivers and the acquisition sequence against both emulators on ptys.

    Starts an LMS200 emulator (at 9600 Bd, cm, as after power-on) measuring ``scene`` from ``mount`` (the
    paper's if None) and a tilt emulator, scans ``plan`` (the paper's 90-line default if None) through
    :class:`~terrain_rl.drivers.acquisition.TiltingScanner`, writing the line record into ``out_dir`` (a
    temporary folder if None) or ``record_path``, and shuts everything down. The scene's ground-truth labels
    are attached to the image when it provides them. ``seed`` seeds the emulators (the tilt unit's stopping
    error, random fault bytes), not the scene. ``lms_faults`` and ``tilt_faults`` are :class:`Fault` objects
    or keyword dicts for :meth:`PtyDevice.inject`. ``on_line`` is passed to
    :meth:`~terrain_rl.drivers.acquisition.TiltingScanner.scan`: it gets each line as it arrives; ``resume``
    and ``overwrite`` too (an existing record is refused without one of them).
    """
    from ..acquisition import TiltingScanner

    plan = plan or ScanPlan.paper_default()
    mount = mount or Mount()
    _warm_up(scene, plan, mount)
    with tempfile.TemporaryDirectory(prefix="terrain_rl_scan_") as tmp:
        folder = Path(out_dir) if out_dir is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        with TiltEmulator(realtime=realtime, seed=seed) as tilt_emu, \
                LMS200Emulator(scene, lambda: tilt_emu.angle_rad, mount=mount, realtime=realtime,
                               seed=seed) as lms_emu:
            for device, faults in ((lms_emu, lms_faults), (tilt_emu, tilt_faults)):
                for fault in faults:
                    fault = fault if isinstance(fault, Fault) else Fault(**fault)
                    device.inject(**fault.__dict__)
            scanner = TiltingScanner.open(lms_emu.path, tilt_emu.path, mount=mount, lms_baud=lms_baud,
                                          record_dir=folder, record_path=record_path, progress=progress,
                                          lms_timeouts=lms_timeouts,
                                          tilt_timeouts=tilt_timeouts)
            with scanner:
                image = scanner.scan(plan, resume=resume, overwrite=overwrite, on_line=on_line)
            labels = _labels_for(image, lms_emu.measurements)
        if labels is not None:
            image.labels = labels
        image.meta["emulated"] = {"realtime": realtime, "seed": seed, "scene": type(scene).__name__,
                                  "lms_faults": list(lms_emu.log), "tilt_faults": list(tilt_emu.log)}
    return image


def _warm_up(scene: Scene, plan: ScanPlan, mount: Mount) -> None:
    """Measure the first line on a copy of the scene, so one-off costs (JIT compilation, caches) are paid before
    the drivers' timeouts run, without advancing the scene's own random stream."""
    origins, directions = sensor_rays(mount, np.deg2rad(plan.beam_angles_deg()), [np.deg2rad(plan.tilt_start_deg)])
    try:
        copy.deepcopy(scene).measure_rays(np.repeat(origins, directions.shape[1], axis=0), directions[0],
                                          units=plan.units)
    except Exception:  # noqa: BLE001 - a scene that cannot be copied is simply not warmed up
        pass


def _labels_for(image: RangeImage, measurements) -> np.ndarray | None:
    """Ground-truth labels per line, matched on the exact tilt angle the emulator measured at."""
    if not measurements or np.all(measurements[0][1] < 0) and all(np.all(m[1] < 0) for m in measurements):
        return None
    by_tilt = {float(t): lab for t, lab in measurements}
    labels = np.full(image.shape, -1, dtype=np.int16)
    for i, tilt in enumerate(image.tilt_angles):
        lab = by_tilt.get(float(tilt))
        if lab is not None and lab.shape == (image.shape[1],):
            labels[i] = lab
    return labels
