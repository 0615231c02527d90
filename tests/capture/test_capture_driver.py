"""drivers.camera: frames from a folder (PNG, JPEG, TIFF, EXIF), corrupt and foreign files, too few frames."""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest
from PIL import Image

from cellctl.errors import CaptureError, DeviceError
from drivers.camera import exif_focal_mm, load_frames, open_source


def _image(seed: int, h: int = 60, w: int = 80) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8)


def test_folder_reads_png_jpeg_tiff_in_name_order_and_exif_focal(tmp_path) -> None:
    cv2.imwrite(str(tmp_path / "b.png"), _image(1))
    cv2.imwrite(str(tmp_path / "a.tif"), _image(2))
    exif = Image.Exif()
    exif[0x8769] = {0x920A: 35.0}  # ExifIFD FocalLength 35 mm
    Image.fromarray(_image(3)[:, :, ::-1]).save(tmp_path / "c.jpg", quality=95, exif=exif)
    (tmp_path / "notes.txt").write_text("not a frame")
    frames = list(open_source(tmp_path))
    assert [f.name for f in frames] == ["a.tif", "b.png", "c.jpg"]
    assert np.array_equal(frames[1].image, _image(1)) and np.array_equal(frames[0].image, _image(2))
    assert frames[2].focal_mm == pytest.approx(35.0) and frames[0].focal_mm is None
    assert exif_focal_mm(tmp_path / "c.jpg") == pytest.approx(35.0)
    assert frames[1].gray.shape == (60, 80) and frames[1].size == (80, 60)


def test_corrupt_frames_are_skipped_with_a_warning_naming_them(tmp_path, caplog) -> None:
    cv2.imwrite(str(tmp_path / "good.png"), _image(1))
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    (tmp_path / "empty.jpg").write_bytes(b"")
    data = cv2.imencode(".jpg", _image(2))[1].tobytes()
    (tmp_path / "truncated.jpg").write_bytes(data[:30])
    with caplog.at_level(logging.WARNING):
        frames = load_frames(tmp_path, min_frames=1)
    assert [f.name for f in frames] == ["good.png"]
    text = caplog.text
    for name in ("broken.png", "empty.jpg", "truncated.jpg"):
        assert name in text


def test_too_few_usable_frames_is_a_capture_error(tmp_path) -> None:
    cv2.imwrite(str(tmp_path / "only.png"), _image(1))
    (tmp_path / "bad.png").write_bytes(b"junk")
    with pytest.raises(CaptureError, match=r"too few usable frames: 1 \(need 3; usable: only.png\)"):
        load_frames(tmp_path, min_frames=3)


def test_missing_folder_and_missing_device(tmp_path) -> None:
    with pytest.raises(CaptureError, match="no such folder"):
        load_frames(tmp_path / "nope")
    with pytest.raises(DeviceError, match="cannot open video device"):
        list(open_source("/dev/video97"))


def test_grayscale_reading(tmp_path) -> None:
    cv2.imwrite(str(tmp_path / "x.png"), _image(4))
    (frame,) = load_frames(tmp_path, grayscale=True)
    assert frame.image.ndim == 2
