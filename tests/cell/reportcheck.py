"""Parse a job's report.html and check every section against the job's own artefacts."""

from __future__ import annotations

import base64
import io
import json
from html.parser import HTMLParser
from pathlib import Path

from PIL import Image

from cellctl.cell.report import SECTIONS


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.sections: dict[str, dict] = {}
        self.cur: dict | None = None
        self.cell: list[str] | None = None
        self.row: list[str] | None = None
        self.external: list[str] = []

    def handle_starttag(self, tag, attrs):  # type: ignore[no-untyped-def]
        a = dict(attrs)
        if tag == "section":
            self.cur = self.sections.setdefault(a["id"], {"tables": [], "imgs": [], "text": ""})
        elif self.cur is None:
            return
        elif tag == "table":
            self.cur["tables"].append([])
        elif tag == "tr":
            self.row = []
        elif tag in ("td", "th"):
            self.cell = []
        elif tag == "img":
            self.cur["imgs"].append((a.get("alt"), a.get("src", "")))
        if tag in ("img", "script", "link") and (a.get("src") or a.get("href") or "").startswith(("http", "/", "file")):
            self.external.append(a.get("src") or a.get("href"))

    def handle_endtag(self, tag):  # type: ignore[no-untyped-def]
        if tag == "section":
            self.cur = None
        elif tag in ("td", "th") and self.row is not None and self.cell is not None:
            self.row.append("".join(self.cell).strip())
            self.cell = None
        elif tag == "tr" and self.row is not None and self.cur is not None:
            self.cur["tables"][-1].append(self.row)
            self.row = None

    def handle_data(self, data):  # type: ignore[no-untyped-def]
        if self.cell is not None:
            self.cell.append(data)
        if self.cur is not None:
            self.cur["text"] += data


def png_size(src: str) -> tuple[int, int]:
    assert src.startswith("data:image/png;base64,"), "images must be inline"
    with Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))) as im:
        im.load()
        return im.size


def check_report(job: Path, executed: bool) -> dict[str, dict]:
    page = _Page()
    page.feed((job / "report.html").read_text())
    s = page.sections
    assert list(s) == list(SECTIONS)
    assert page.external == []
    rec = json.loads((job / "reconstruct" / "report.json").read_text())
    t1 = s["table1"]["tables"][0]
    assert t1[0][1:] == rec["table1"]["columns"]
    for row in t1[1:]:
        want = rec["table1"][row[0]]
        assert [float(x) for x in row[1:]] == [round(v, 4) for v in want] or \
            all(abs(float(x) - v) <= 5e-5 for x, v in zip(row[1:], want))
    fl = json.loads((job / "flatten" / "flatten.json").read_text())["iterations"]
    t2 = s["table2"]["tables"][0]
    assert t2[0] == ["Iteration", "Distance mean (%)", "Distance max (%)", "Angle mean (%)", "Angle max (%)", "Total (%)"]
    assert len(t2) - 1 == len(fl)
    for row, it in zip(t2[1:], fl):
        assert int(row[0]) == it["iteration"]
        assert abs(float(row[5]) - it["total"]) <= 5e-5
    per_view = s["residuals"]["tables"][0]
    assert [r[0] for r in per_view[1:]] == [v["frame"] for v in rec["per_view"]]
    for key in ("residuals", "model", "distortion", "pattern") + (("executed",) if executed else ()):
        imgs = s[key]["imgs"]
        assert len(imgs) == 1, key
        w, h = png_size(imgs[0][1])
        assert w >= 200 and h >= 200, key
    if not executed:
        assert s["executed"]["imgs"] == [] and "not produced yet" in s["executed"]["text"]
    man = json.loads((job / "manifest.json").read_text())["stages"]
    tim = {r[0]: r[1] for r in s["timings"]["tables"][0][1:]}
    for stage, rec_ in man.items():
        if rec_.get("ok"):
            assert abs(float(tim[stage]) - rec_["ok"]["duration_s"]) <= 0.006
    return s
