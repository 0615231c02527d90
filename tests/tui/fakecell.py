"""A small in-test stand-in for ``cellctl.cell.CellJob`` (docs/contracts.md, "Contracts for the cell"),
with fixed data, for the unit and snapshot tests of the screens. The Pilot flows of the whole cell use
the real job (tests/tui/test_tui_cell.py).

Its ``run`` behaves as the contract says: progress events, a cancel that leaves every output as it was
(outputs written to a staging folder and renamed in on success), RunCancelled.
"""

from __future__ import annotations

import json
import shutil
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

# the contract's value types are the real ones; only the job's behaviour is faked
from cellctl.cell.types import (STAGES, FrameInfo, ParamError, ParamSpec, ProgressEvent,  # noqa: F401
                                RunCancelled, StageState)

SPECS = {
    "flatten": [ParamSpec("max_iter", "int", 30, 1, 500, help="energy minimisation iterations"),
                ParamSpec("angle_weight", "float", 1.0, 0.0, 10.0, help="weight of the angle term"),
                ParamSpec("stretch_limit", "float", 2.0, 0.0, 50.0, unit="%", help="largest edge strain allowed")],
    "cam": [ParamSpec("tool", "choice", "knife", choices=("knife", "laser", "plasma", "router"))],
}
TABLE2 = [(0, 1.2535, 33.4477, 0.0994, 1.8206, 1.3529), (1, 0.1688, 2.9025, 0.159, 2.0219, 0.3278),
          (2, 0.0881, 0.6932, 0.0772, 0.4116, 0.1653), (3, 0.0831, 0.5025, 0.0663, 0.3744, 0.1494)]
PROGRAM = ("G21 G90 G94 G54\nG0 Z5\nG0 X10 Y10\nG1 Z-1 F300\nG1 X60 F1200\nG2 X80 Y30 I0 J20\nG1 Y60\n"
           "G3 X60 Y80 I-20 J0\nG1 X10\nG1 Y10\nG0 Z5\nG0 X100 Y20\nG1 Z-1 F300\nG1 X140 F1200\nG1 Y60\n"
           "G1 X100\nG1 Y20\nG0 Z5\nG0 X0 Y0\n")


class FakeCellJob:
    """Fixed data: six frames, a reconstruction report, a flatten report and map, a G-code program."""

    def __init__(self, root: Path, fresh_until: str = "cam", step_s: float = 0.0, steps: int = 4) -> None:
        self.root = root
        self.step_s = step_s       # seconds per progress step of run (a cancellable window)
        self.steps = steps         # progress steps per stage (flatten reports a Table 2 row in the first 4)
        self.values = {s: {p.name: p.default for p in specs} for s, specs in SPECS.items()}
        self._excluded: set[str] = set()
        root.mkdir(parents=True, exist_ok=True)
        (root / "frames").mkdir(exist_ok=True)
        rng = np.random.default_rng(7)
        for i in range(6):
            p = root / "frames" / f"view_{i:02d}.png"
            if not p.exists():
                img = (np.linspace(0, 255, 96)[None, :, None] * np.ones((64, 1, 3)) * ((i + 1) / 6)).astype(np.uint8)
                img[20:44, 10 + i * 10:30 + i * 10] = (240, 240, 240)
                Image.fromarray(img).save(p)
        self._errors = [0.21, 0.18, 0.35, 0.27, 0.19, 0.24]
        self._points = rng.normal(size=(200, 3)) * (60, 40, 8)
        n = STAGES.index(fresh_until) + 1
        self._state = {s: ("fresh" if i < n else "never") for i, s in enumerate(STAGES)}
        for s in STAGES[:n]:
            self._write_outputs(s, self.root / s)

    # ---------------------------------------------------------------- API
    def status(self) -> list[StageState]:
        figs = {"import": {"frames": 6}, "calibrate": {"rms_px": 0.231, "views": 6},
                "reconstruct": {"points": 200, "rms_px": 0.412}, "model": {"triangles": 362},
                "flatten": {"distance_max_pct": 0.5025, "iterations": 3}, "cam": {"pieces": 2, "estimate_s": 41.5},
                "cut": {}}
        return [StageState(s, self._state[s], figs[s] if self._state[s] == "fresh" else {},
                           1.5 if self._state[s] == "fresh" else None) for s in STAGES]

    def param_specs(self, stage: str) -> list[ParamSpec]:
        return list(SPECS.get(stage, []))

    def params(self, stage: str) -> dict[str, Any]:
        return dict(self.values.get(stage, {}))

    def set_param(self, stage: str, name: str, raw: str) -> Any:
        spec = {p.name: p for p in SPECS[stage]}[name]
        try:
            value: Any = {"int": int, "float": float}.get(spec.kind, str)(raw)
        except ValueError:
            raise ParamError(stage, name, f"{raw!r} is not a {spec.kind}") from None
        if spec.minimum is not None and value < spec.minimum or spec.maximum is not None and value > spec.maximum:
            raise ParamError(stage, name, f"{raw} is outside {spec.minimum}..{spec.maximum}")
        if spec.kind == "choice" and value not in spec.choices:
            raise ParamError(stage, name, f"choose one of {spec.choices}")
        if stage == "flatten" and name == "max_iter" and value == 13:
            raise ParamError(stage, name, "13 iterations is unlucky (a rule only the job knows)")
        self.values[stage][name] = value
        self._stale_from(stage)
        return value

    def frames(self) -> list[FrameInfo]:
        fresh = self._state["calibrate"] == "fresh"
        return [FrameInfo(p.name, p, "0" * 64, p.name in self._excluded, 4 if fresh else None,
                          120 + 3 * i if fresh else None, self._errors[i] if fresh else None)
                for i, p in enumerate(sorted((self.root / "frames").glob("*.png")))]

    def exclude_frame(self, name: str, excluded: bool = True) -> None:
        (self._excluded.add if excluded else self._excluded.discard)(name)
        self._stale_from("calibrate")

    def artefact(self, stage: str, name: str) -> Path:
        ext = {"report": "json", "points": "ply", "distortion": "png", "program": "nc"}.get(name, "bin")
        return self.root / stage / f"{name}.{ext}"

    def run(self, *, until: str | None = None, from_: str | None = None, force: Sequence[str] = (),
            cut: bool = False, progress: Callable[[ProgressEvent], None] | None = None,
            cancel: threading.Event | None = None, controller: Any = None) -> list[StageState]:
        last = STAGES.index(until or "cam")
        first = STAGES.index(from_) if from_ else 0
        todo = [s for s in STAGES[first:last + 1] if s in force or self._state[s] != "fresh"]
        for s in todo:
            staging = self.root / f".{s}.staging"
            staging.mkdir(exist_ok=True)
            for k in range(self.steps):
                if cancel is not None and cancel.is_set():
                    shutil.rmtree(staging)
                    raise RunCancelled(f"{s} cancelled")
                data = dict(zip(("iteration", "distance_mean", "distance_max", "angle_mean", "angle_max", "total"),
                                TABLE2[k])) if s == "flatten" and k < len(TABLE2) else {}
                if progress:
                    progress(ProgressEvent(s, k / self.steps, f"step {k + 1}/{self.steps}", data))
                time.sleep(self.step_s)
            self._write_outputs(s, staging)
            shutil.rmtree(self.root / s, ignore_errors=True)
            staging.rename(self.root / s)
            self._state[s] = "fresh"
        return self.status()

    # -------------------------------------------------------------- data
    def _stale_from(self, stage: str) -> None:
        for s in STAGES[STAGES.index(stage):]:
            if self._state[s] == "fresh":
                self._state[s] = "stale"

    def _write_outputs(self, stage: str, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        if stage == "reconstruct":
            views = [{"frame": f"view_{i:02d}.png", "rms_px": e} for i, e in enumerate(self._errors * 3)]
            rep = {"table1": {"Average": [0.21, 0.19, 0.24, 0.41, 1.10], "Maximum": [0.33, 0.38, 0.41, 0.62, 1.95]},
                   "per_view": views,   # |r| of 600 dot observations: Rayleigh, sigma 0.3 px (fixed seed)
                   "residuals": {"unit": "px", "dots": np.round(np.random.default_rng(11).rayleigh(0.3, 600), 4).tolist()}}
            (out / "report.json").write_text(json.dumps(rep))
            lines = ["ply", "format ascii 1.0", f"element vertex {len(self._points)}", "property double x",
                     "property double y", "property double z", "property double sx", "property double sy",
                     "property double sz", "property int n_views", "end_header"]
            lines += [f"{x:.4f} {y:.4f} {z:.4f} 0.1 0.1 0.1 3" for x, y, z in self._points]
            (out / "points.ply").write_text("\n".join(lines) + "\n")
        elif stage == "flatten":
            rows = [dict(zip(("iteration", "distance_mean", "distance_max", "angle_mean", "angle_max", "total"), r))
                    for r in TABLE2]
            rep = {"iterations": rows, "stretch": {"limit_pct": 0.45, "edges_over": 3, "edges_total": 1040,
                                                   "max_strain_pct": 0.5025, "exceeded": True,
                                                   "worst": [{"strain_pct": 0.5025, "at_flat_mm": [12.5, 80.0]}]}}
            (out / "report.json").write_text(json.dumps(rep))
            img = Image.new("RGB", (120, 80), (255, 255, 255))
            px = img.load()
            for x in range(10, 110):
                for y in range(10, 70):
                    t = (x - 10) / 100
                    px[x, y] = (int(255 * t), int(255 * (1 - abs(2 * t - 1))), int(255 * (1 - t)))
            img.save(out / "distortion.png")
        elif stage == "cam":
            (out / "program.nc").write_text(PROGRAM)

