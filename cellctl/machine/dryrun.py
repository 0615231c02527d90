"""A dry run target for a Modbus cutter: the cellctl Modbus cutter simulator, started as its own process
(``cellctl sim modbus``) on 127.0.0.1 with the job's register map, travel envelope and kinematics, and
reached by its URL exactly like hardware. A Modbus motion controller has no check mode of its own (no
``$C``), so ``cellctl stream --check`` runs the job here: every block is written, accepted and executed
in simulated time, and an envelope or block alarm ends the dry run as it would end the real job.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
from pathlib import Path

from cellctl.errors import DeviceError
from cellctl.machine.controller import MachineController
from cellctl.modbus_profiles import RegisterMap
from cellctl.profile import MachineProfile

#: simulated seconds per real second of a dry run
DRY_RUN_TIME_SCALE = 1000.0


class ModbusDryRun:
    """The simulator process and a started :class:`MachineController` on it; :meth:`close` ends both."""

    def __init__(self, profile: MachineProfile, rmap: RegisterMap, time_scale: float = DRY_RUN_TIME_SCALE) -> None:
        from cellctl.machine.modbus import ModbusMachine

        cmd = [sys.executable, "-m", "cellctl.cli", "sim", "modbus", "--tcp", "127.0.0.1:0",
               "--time-scale", f"{time_scale:g}"]
        if Path(profile.source).is_file():
            cmd += ["--machine", profile.source]
        if Path(rmap.source).is_file():
            cmd += ["--profile", rmap.source]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        self.url = self.proc.stdout.readline().strip()
        if not self.url.startswith("tcp://"):
            err = self.proc.communicate(timeout=10)[1] if self.proc.poll() is not None else ""
            self.close()
            raise DeviceError(f"the Modbus cutter simulator for the dry run did not start: {err.strip()[-200:]}")
        self.controller = MachineController(ModbusMachine(self.url, rmap, profile))
        try:
            self.controller.open()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        ctl = getattr(self, "controller", None)
        if ctl is not None:
            ctl.close()
        if self.proc.poll() is None:
            self.proc.terminate()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.communicate(timeout=10)
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def modbus_dry_run(profile: MachineProfile, rmap: RegisterMap) -> ModbusDryRun:
    """Start the dry-run target for ``profile`` and ``rmap``."""
    return ModbusDryRun(profile, rmap)


__all__ = ["ModbusDryRun", "modbus_dry_run", "DRY_RUN_TIME_SCALE"]
