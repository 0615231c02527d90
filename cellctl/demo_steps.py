"""The stages ``make demo`` chains, in order (see :mod:`cellctl.demo`)."""

from __future__ import annotations

from pathlib import Path

from cellctl.demo import Step, cellctl


def _capture(out: Path) -> list[str]:
    cellctl("sim", "camera", "--scene", "saddle", "--views", "12", "--seed", "1", "-o", str(out / "frames"))
    return []


def _calibrate(out: Path) -> list[str]:
    cellctl("calibrate", str(out / "frames" / "calibration"), "-o", str(out / "camera.json"))
    return []


def _reconstruct(out: Path) -> list[str]:
    cellctl("reconstruct", str(out / "frames"), "--camera", str(out / "camera.json"), "-o", str(out / "model"))
    return []


def _flatten(out: Path) -> list[str]:
    cellctl("flatten", str(out / "model"), "-o", str(out / "pattern.dxf"), "--report", str(out / "flatten.json"),
            "--map", str(out / "distortion.png"), "--flat-mesh", str(out / "flat.obj"))
    return []


def _cam(out: Path) -> list[str]:
    cellctl("cam", str(out / "pattern.dxf"), "-o", str(out / "pattern.nc"), "--preview", str(out / "pattern.svg"),
            "--report", str(out / "cam.json"))
    return []


STEPS = [
    Step("capture: synthetic camera frames", ("sim_camera",), _capture,
         lambda o: [o / "frames", o / "frames" / "truth.json"]),
    Step("calibrate the camera", ("calibrate",), _calibrate, lambda o: [o / "camera.json"]),
    Step("reconstruct", ("reconstruct",), _reconstruct, lambda o: [o / "model" / "points.ply", o / "model" / "report.json"]),
    Step("flatten to a pattern", ("flatten",), _flatten, lambda o: [o / "pattern.dxf", o / "flatten.json"]),
    Step("CAM: pattern to G-code", ("cam",), _cam, lambda o: [o / "pattern.nc", o / "cam.json"]),
]
