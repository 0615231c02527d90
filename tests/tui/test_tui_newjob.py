"""The new-job form: ``cellctl tui`` without a job (or with a folder that is not one) offers it; each
field is checked with the reason at the field; on submit create_job runs in a worker and the Job screen
opens the new job. Expected values come from the source frames themselves (their bytes' sha256)."""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

import cv2
import numpy as np

import cellctl.commands.tui as tui_cmd
from cellctl.tui import CellApp
from cellctl.tui.screens.job import JobScreen
from tests.tui.tuikit import until


def _frames(folder: Path, n: int = 4) -> dict[str, str]:
    folder.mkdir()
    out = {}
    for i in range(n):
        p = folder / f"view_{i}.png"
        img = np.zeros((120, 160, 3), np.uint8)
        cv2.circle(img, (40 + 20 * i, 60), 15, (255, 255, 255), -1)
        cv2.imwrite(str(p), img)
        out[p.name] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _reason(app: CellApp, name: str) -> str:
    return str(app.screen.query_one(f"#reason-{name}").render())


async def test_make_a_job_from_a_frames_folder_through_the_form(tmp_path: Path) -> None:
    sums = _frames(tmp_path / "photos")
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "x.txt").write_text("x")
    root = tmp_path / "part-17"
    app = CellApp(None, new_job=str(root), connect=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await until(pilot, lambda: app.screen.query("#field-folder"), 5, "the new-job form")
        assert app.screen.query_one("#field-folder").value == str(root)
        field = lambda name: app.screen.query_one(f"#field-{name}")  # noqa: E731
        # bad fields are refused at the field, with the reason, and nothing is made
        field("folder").value = str(tmp_path / "taken")
        field("source").value = str(tmp_path / "nowhere")
        field("machine").value = str(tmp_path / "no-such.toml")
        field("kind").value = "scan"
        await pilot.pause(0.1)
        assert "folder exists and is not empty" in _reason(app, "folder")
        assert "choose one of frames, sim, camera" in _reason(app, "kind")
        assert "no-such.toml" in _reason(app, "machine")
        field("kind").value = "frames"
        await pilot.pause(0.1)
        assert "no such folder of frames" in _reason(app, "source")       # checked again for its kind
        field("kind").value = "sim"
        await pilot.pause(0.1)
        assert "no such scene" in _reason(app, "source")
        field("kind").value = "frames"
        await pilot.press("ctrl+s")
        await pilot.pause(0.2)
        assert app.screen.query("#field-folder") and app.stage_run is None and app.job is None
        assert not root.exists() and sorted(p.name for p in (tmp_path / "taken").iterdir()) == ["x.txt"]
        # good values: the job is made in a worker and the Job screen opens it
        field("folder").value = str(root)
        field("source").value = str(tmp_path / "photos")
        field("machine").value = ""
        await pilot.pause(0.1)
        assert all(_reason(app, n) == "" for n in ("folder", "kind", "source", "machine"))
        await pilot.press("ctrl+s")
        await until(pilot, lambda: app.job is not None and app.stage_run is None, 30, "job made")
        assert isinstance(app.screen, JobScreen) and str(root) in str(app.screen.query_one("#job-title").render())
        assert (root / "job.toml").is_file() and "made from frames (4 frames)" in app.message
        assert {f.name: f.sha256 for f in app.job.frames()} == sums          # byte copies of the photos
        assert "never" in str(app.screen.query_one("#stages").get_row_at(0)[1])            # import not run yet
        await pilot.press("n")                                               # a real job: the import runs
        await until(pilot, lambda: app.stage_run is None and "done" in app.message, 60, "import")
        assert app.job.status()[0].state == "fresh" and app.job.status()[0].figures["frames"] == 4
        await pilot.press("q")


def test_cellctl_tui_offers_the_form_without_a_job(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    seen: list[dict] = []
    monkeypatch.setattr(tui_cmd, "_run_app", lambda args, profile, url, **kw: seen.append(kw) or 0)
    parser = argparse.ArgumentParser()
    tui_cmd.register(parser.add_subparsers())
    for argv, folder in ((["tui"], ""), (["tui", str(tmp_path / "new")], str(tmp_path / "new"))):
        args = parser.parse_args(argv)
        assert args.func(args) == 0
        assert seen[-1]["job"] is None and seen[-1]["new_job"] == folder
