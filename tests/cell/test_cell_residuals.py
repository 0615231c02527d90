"""reconstruct's report.json keeps every observation's image residual |r| (px), and the TUI's Model
screen histograms those. Expected values: the report's own per-view and overall RMS (written by
another code path from the adjustment's residual vectors) and bin counts made here by hand."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cellctl.cell import open_job
from cellctl.tui import CellApp

# textual-image 0.12 still calls Pillow's Image.getdata (deprecated in Pillow 13, works until 14)
pytestmark = pytest.mark.filterwarnings("ignore:Image.Image.getdata is deprecated:DeprecationWarning")


def _report(job: Path) -> dict:
    return json.loads((job / "reconstruct" / "report.json").read_text())


def test_report_keeps_every_observation_residual(job: Path) -> None:
    rep = _report(job)
    res = rep["residuals"]
    dots, views = res["dots"], res["dot_views"]
    assert res["unit"] == "px" and len(dots) == len(views) == rep["observations"] > 100
    assert len(res["targets"]) == rep["target_observations"]
    assert all(d >= 0 for d in dots)
    rms = math.sqrt(sum(d * d for d in dots) / len(dots))
    assert abs(rms - rep["rms_px"]) < 1e-4 and abs(max(dots) - rep["max_px"]) < 1e-4
    for i, v in enumerate(rep["per_view"]):                      # the per-view figures from the same residuals
        mine = [d for d, k in zip(dots, views) if k == i]
        assert len(mine) == v["dots"]
        if mine:
            assert abs(math.sqrt(sum(d * d for d in mine) / len(mine)) - v["rms_px"]) < 1e-4
            assert abs(max(mine) - v["max_px"]) < 1e-4


async def test_model_screen_histograms_the_written_residuals(job: Path) -> None:
    dots = _report(job)["residuals"]["dots"]
    bins, top = 20, max(dots)
    width = top / bins
    expected = [0] * bins
    for d in dots:                                               # by hand: [lo, hi), the largest in the last bin
        expected[min(int(d / width), bins - 1)] += 1
    app = CellApp(None, job=open_job(job), first_screen="model", connect=False)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause(0.3)
        hist = app.screen.query_one("#residuals")
        assert sum(hist.counts) == len(dots)
        assert hist.edges[0] == 0.0 and abs(hist.edges[-1] - top) < 1e-12
        # a value exactly on an edge may fall either side of float rounding: allow that one move
        assert sum(abs(a - b) for a, b in zip(hist.counts, expected)) <= 2 * sum(
            1 for d in dots if abs(d / width - round(d / width)) < 1e-9 and 0 < round(d / width) < bins)
        await pilot.press("q")
