"""Pilot flow of the Capture screen's grab: a video file made with cv2.VideoWriter stands in for the
live camera (VideoCapture opens it the same way and it plays in real time). Expected values come from
the job's own frames.json and the frames' pixels (frame i of the video is grey level 40 + 5 i)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cellctl.cell import create_job
from cellctl.tui import CellApp
from tests.tui.tuikit import until
from tests.videos import grey_ramp_video

FPS, N = 10.0, 20   # a 2 s "live" stream


@pytest.fixture
def video(tmp_path: Path) -> Path:
    """N frames at FPS; frame i is uniformly grey level 40 + 5 i (so a grab names its frame)."""
    return grey_ramp_video(tmp_path / "camera.avi", N, FPS)


def _index(job: Path) -> list[str]:
    return sorted(json.loads((job / "frames.json").read_text())["views"])


async def _grab(pilot, app: CellApp, source: Path, count: int, interval: float) -> None:  # type: ignore[no-untyped-def]
    await pilot.press("g")
    await until(pilot, lambda: app.screen.query("#field-source"), 5, "grab form")
    for name, value in (("source", str(source)), ("count", str(count)), ("interval", str(interval))):
        app.screen.query_one(f"#field-{name}").value = value
    await pilot.press("ctrl+s")


async def test_capture_screen_grabs_frames_from_a_live_camera(video: Path, tmp_path: Path) -> None:
    root = tmp_path / "job"
    job = create_job(root, camera=str(video), grab=3, interval_s=0.1)
    app = CellApp(None, job=job, first_screen="capture", connect=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause(0.2)
        frames = app.screen.query_one("#frames")
        assert frames.row_count == 3
        # a bad field is refused at the field, with the reason; nothing starts
        await pilot.press("g")
        await until(pilot, lambda: app.screen.query("#field-count"), 5, "grab form")
        app.screen.query_one("#field-count").value = "0"
        await pilot.press("ctrl+s")
        await pilot.pause(0.1)
        assert "give 1 to 500" in str(app.screen.query_one("#reason-count").render())
        assert app.stage_run is None
        await pilot.press("escape")
        # three grabs 0.2 s apart: the list shows them, as frames.json has them
        await _grab(pilot, app, video, 3, 0.2)
        await until(pilot, lambda: app.stage_run is None and "grabbed" in app.message, 30, "grab")
        assert _index(root) == [f"grab_{k:03d}.png" for k in range(6)]
        assert [frames.get_row_at(i)[0] for i in range(frames.row_count)] == _index(root)
        assert "import and after are stale" in app.message
        # the stream ends (2 s) before the fourth grab 1 s apart: one line, the grabbed frames kept
        await _grab(pilot, app, video, 4, 1.0)
        await until(pilot, lambda: app.stage_run is None, 30, "grab to the end")
        assert "video ended" in app.message and "\n" not in app.message
        kept = _index(root)
        assert len(kept) == 8 and f"the {len(kept) - 6} frames grabbed before are kept" in app.message
        assert frames.row_count == 8 and sorted(p.name for p in (root / "frames").glob("*.png")) == kept
        # cancel (c) after the first of five grabs 1 s apart: what was grabbed stays
        await _grab(pilot, app, video, 5, 1.0)
        await until(pilot, lambda: len(_index(root)) == 9 or (app.stage_run and "grab_008" in app.stage_run.message),
                    30, "first grab")
        await pilot.press("c")
        await until(pilot, lambda: app.stage_run is None, 10, "cancelled")
        assert "cancelled" in app.message and _index(root) == [f"grab_{k:03d}.png" for k in range(9)]
        assert frames.row_count == 9
        await pilot.press("q")
