"""The capture commands end to end: cellctl sim camera, cellctl calibrate, and their bad input."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from cellctl.cli import main


def test_sim_camera_then_calibrate(tmp_path, capsys) -> None:
    out = tmp_path / "frames"
    rc = main(["sim", "camera", "--scene", "cone", "--views", "2", "--seed", "3", "--resolution", "1024x683",
               "--calib-views", "6", "--spurious", "0.1", "--format", "jpg", "-o", str(out)])
    assert rc == 0
    assert "2 views of cone" in capsys.readouterr().out
    assert sorted(p.name for p in out.glob("view_*")) == ["view_000.jpg", "view_001.jpg"]
    truth = json.loads((out / "truth.json").read_text())
    assert truth["scene"] == "cone" and truth["developable"] and len(truth["views"]) == 2
    assert truth["image_size"] == [1024, 683] and all(v["spurious"] for v in truth["views"])
    assert (out / "plate.json").is_file() and (out / "calibration" / "board.json").is_file()
    rc = main(["calibrate", str(out), "-o", str(tmp_path / "camera.json")])
    assert rc == 0
    cam = json.loads((tmp_path / "camera.json").read_text())
    assert {"K", "dist", "image_size", "rms_px", "per_view_errors"} <= set(cam)
    assert cam["image_size"] == [1024, 683] and len(cam["per_view_errors"]) >= 4
    assert abs(cam["K"][0][0] / truth["K"][0][0] - 1) < 5e-3


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    return err[-1]


def test_calibrate_missing_folder(tmp_path, capsys) -> None:
    rc = main(["calibrate", str(tmp_path / "none"), "-o", str(tmp_path / "c.json"), "--pattern", "charuco",
               "--rows", "9", "--cols", "12", "--size", "40", "--marker-size", "30"])
    assert rc != 0
    assert "no such folder" in _error_line(capsys)
    assert not (tmp_path / "c.json").exists()


def test_calibrate_without_board_description(tmp_path, capsys) -> None:
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((50, 50), np.uint8))
    rc = main(["calibrate", str(tmp_path), "-o", str(tmp_path / "c.json")])
    assert rc == 2
    assert "no board.json; give --pattern --rows --cols --size" in _error_line(capsys)


def test_calibrate_frames_of_something_else(tmp_path, capsys) -> None:
    rng = np.random.default_rng(0)
    for i in range(4):
        cv2.imwrite(str(tmp_path / f"holiday_{i}.jpg"), rng.integers(0, 255, (180, 240), dtype=np.uint8))
    rc = main(["calibrate", str(tmp_path), "-o", str(tmp_path / "c.json"), "--pattern", "chessboard",
               "--rows", "6", "--cols", "9", "--size", "25"])
    assert rc != 0
    line = _error_line(capsys)
    assert "only 0 of 4 frames show the chessboard board" in line and "holiday_0.jpg" in line
    assert not (tmp_path / "c.json").exists()


def test_calibrate_too_few_views_keeps_the_old_camera_file(tmp_path, capsys, saddle_session) -> None:
    src = saddle_session / "calibration"
    for name in ("board.json", "calib_000.png", "calib_001.png"):
        shutil.copy(src / name, tmp_path / name)
    (tmp_path / "calib_002.png").write_bytes(b"corrupt")
    old = tmp_path / "camera.json"
    old.write_text('{"previous": true}')
    rc = main(["calibrate", str(tmp_path), "-o", str(old)])
    assert rc != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert "too few usable frames: 2 (need 4" in err[-1] and "calib_000.png" in err[-1]
    assert any("calib_002.png" in w and "skipping frame" in w for w in err[:-1])
    assert json.loads(old.read_text()) == {"previous": True}


def test_calibrate_corrupt_frame_warns_and_names_it(tmp_path, capsys, saddle_session) -> None:
    src = saddle_session / "calibration"
    shutil.copytree(src, tmp_path / "cal")
    (tmp_path / "cal" / "calib_005.png").write_bytes(b"\x89PNG broken")
    rc = main(["calibrate", str(tmp_path / "cal"), "-o", str(tmp_path / "camera.json")])
    assert rc == 0
    err = capsys.readouterr().err
    assert "calib_005.png" in err and "skipping frame" in err
    cam = json.loads((tmp_path / "camera.json").read_text())
    assert "calib_005.png" not in cam["per_view_errors"] and len(cam["per_view_errors"]) == 7


@pytest.mark.parametrize("argv,needle", [
    (["--views", "0"], "--views 0"),
    (["--spurious", "2"], "--spurious 2"),
    (["--dot-pitch", "5", "--dot-radius", "2.5"], "--dot-pitch 5"),
])
def test_sim_camera_bad_options(tmp_path, capsys, argv, needle) -> None:
    rc = main(["sim", "camera", *argv, "-o", str(tmp_path / "x")])
    assert rc == 2 and needle in _error_line(capsys)


def test_sim_camera_bad_resolution(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit):
        main(["sim", "camera", "--resolution", "big", "-o", str(tmp_path / "x")])
    assert "WxH" in capsys.readouterr().err


def test_sim_camera_will_not_mix_two_captures(tmp_path, capsys) -> None:
    out = tmp_path / "frames"
    common = ["sim", "camera", "--resolution", "320x214", "--calib-views", "0", "-o", str(out)]
    assert main([*common, "--views", "3"]) == 0
    assert main([*common, "--views", "2"]) == 2
    assert "already holds a capture" in _error_line(capsys)
    assert len(list(out.glob("view_*.png"))) == 3
    assert main([*common, "--views", "2", "--overwrite"]) == 0
    assert sorted(p.name for p in out.glob("view_*.png")) == ["view_000.png", "view_001.png"]
    assert len(json.loads((out / "truth.json").read_text())["views"]) == 2
