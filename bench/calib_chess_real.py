"""Benchmark: chessboard detection and calibration on real webcam photos (OpenCV's left/right samples).

Per view: does ``findChessboardCornersSB`` find the 9x6 board with default flags, with
``CALIB_CB_ACCURACY``, does the classic ``findChessboardCorners`` find it, and which result
``cellctl``'s detector kept.  Then per camera, side by side, the calibration RMS (px, against each
method's own corners) and the leave-one-view-out held-out error (calibrate on the other views, fit
only the held-out view's pose, RMS px over all held-out views) for:

* ours: both detectors, the per-view result closer to a smooth board map;
* SB: ``findChessboardCornersSB`` default flags (views it misses are lost);
* OpenCV sample: classic + ``cornerSubPix`` 11x11, as OpenCV's calibration sample does (its result
  for the left camera is in left_intrinsics.yml: 0.3926 px).

Run: .venv/bin/python bench/calib_chess_real.py; writes bench/results/calib_chess_real.json.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cellctl.fsio import atomic_write_text  # noqa: E402
from cellctl.photogrammetry.boards import BoardSpec, find_chessboard  # noqa: E402

DATA = ROOT / "tests" / "data" / "calib" / "opencv_stereo_chess9x6"
SIZE = (9, 6)
SPEC = BoardSpec("chessboard", 6, 9, 25.0)
OBJ = SPEC.object_points().astype(np.float32)
CRIT = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.1)


def detections(gray: np.ndarray) -> dict[str, np.ndarray | None]:
    ok, sb = cv2.findChessboardCornersSB(gray, SIZE)
    ok_cl, cl = cv2.findChessboardCorners(gray, SIZE)
    ours, which = find_chessboard(gray, SIZE, SPEC.object_points())
    return {"ours": ours, "ours_from": which, "sb": sb.reshape(-1, 2) if ok else None,
            "sb_accuracy": cv2.findChessboardCornersSB(gray, SIZE, flags=cv2.CALIB_CB_ACCURACY)[0],
            "opencv_sample": cv2.cornerSubPix(gray, cl, (11, 11), (-1, -1), CRIT).reshape(-1, 2) if ok_cl else None}


def calibrate(points: list[np.ndarray]) -> tuple[float, np.ndarray, np.ndarray]:
    rms, K, dist, _, _ = cv2.calibrateCamera([OBJ] * len(points), [np.float32(p).reshape(-1, 1, 2) for p in points],
                                             (640, 480), None, None)
    return float(rms), K, dist


def held_out(points: list[np.ndarray]) -> float:
    errs = []
    for i, p in enumerate(points):
        _, K, dist = calibrate(points[:i] + points[i + 1:])
        _, rvec, tvec = cv2.solvePnP(OBJ, np.float32(p), K, dist)
        proj = cv2.projectPoints(OBJ, rvec, tvec, K, dist)[0].reshape(-1, 2)
        errs.append(np.sum((proj - p) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(errs))))


def main() -> int:
    out: dict = {"views": {}, "cameras": {}}
    for side in ("left", "right"):
        found: dict[str, list[np.ndarray]] = {"ours": [], "sb": [], "opencv_sample": []}
        for p in sorted(DATA.glob(f"{side}*.jpg")):
            d = detections(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE))
            out["views"][p.name] = {"sb_default": d["sb"] is not None, "sb_accuracy": bool(d["sb_accuracy"]),
                                    "classic": d["opencv_sample"] is not None, "ours_from": d["ours_from"]}
            for k in found:
                if d[k] is not None:
                    found[k].append(d[k])
        cams = {}
        for k, pts in found.items():
            rms, K, _ = calibrate(pts)
            cams[k] = {"views": len(pts), "rms_px": rms, "held_out_px": held_out(pts), "fx": float(K[0, 0])}
        out["cameras"][side] = cams
    print(f"{'view':12} {'SB':>5} {'SB acc':>7} {'classic':>8}  ours from")
    for name, v in out["views"].items():
        print(f"{name:12} {'yes' if v['sb_default'] else 'NO':>5} {'yes' if v['sb_accuracy'] else 'NO':>7} "
              f"{'yes' if v['classic'] else 'NO':>8}  {v['ours_from']}")
    print(f"\n{'camera':6} {'method':14} {'views':>5} {'RMS px':>8} {'held-out px':>12} {'fx':>8}")
    for side, cams in out["cameras"].items():
        for k, c in cams.items():
            print(f"{side:6} {k:14} {c['views']:5d} {c['rms_px']:8.4f} {c['held_out_px']:12.4f} {c['fx']:8.2f}")
    ref = cv2.FileStorage(str(DATA / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    out["opencv_reference_left"] = {"rms_px": ref.getNode("avg_reprojection_error").real(),
                                    "fx": float(ref.getNode("camera_matrix").mat()[0, 0])}
    print(f"OpenCV's own left calibration (left_intrinsics.yml): {out['opencv_reference_left']['rms_px']:.4f} px, "
          f"fx {out['opencv_reference_left']['fx']:.2f}")
    res = ROOT / "bench" / "results"
    res.mkdir(parents=True, exist_ok=True)
    atomic_write_text(res / "calib_chess_real.json", json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
