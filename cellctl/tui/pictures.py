"""Pictures and plots in the terminal, drawn by well-kept libraries.

``Picture`` shows a Pillow image with textual-image: the terminal's graphics protocol where it has
one (Kitty's, Sixel), half-block characters otherwise (tmux, SSH, plain xterm). ``CELLCTL_TUI_PICTURES=
halfcell`` forces the half-block renderer (the tests do, so their screens do not depend on the
terminal). ``Histogram`` is a textual-plotext bar histogram (its bins counted with numpy).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

# textual-image asks the terminal about its graphics support and cell size when it is imported; that
# must happen before Textual owns the terminal, or the answer arrives as key presses.
import textual_image.widget as tiw
from PIL import Image as PILImage
from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import Static
from textual_plotext import PlotextPlot


def _image_class() -> type:
    mode = os.environ.get("CELLCTL_TUI_PICTURES", "auto").lower()
    return {"halfcell": tiw.HalfcellImage, "unicode": tiw.UnicodeImage}.get(mode, tiw.Image)


class Picture(Vertical):
    """A captioned image; ``show(None, text)`` shows only the text (nothing to draw yet)."""

    DEFAULT_CSS = """
    Picture { height: auto; border: round $panel; }
    Picture > .picture-image { width: auto; height: auto; }
    Picture > .picture-caption { color: $text-muted; }
    """

    def __init__(self, caption: str = "", *, rows: int | None = None, id: str | None = None) -> None:  # noqa: A002
        super().__init__(id=id)
        self._caption = caption
        self._rows = rows    # terminal rows for the image (None: as the image needs)

    def compose(self) -> ComposeResult:
        img = _image_class()(None, classes="picture-image")
        if self._rows is not None:
            img.styles.height = self._rows
        yield img
        yield Static(self._caption, classes="picture-caption")

    def show(self, image: PILImage.Image | None, caption: str) -> None:
        img = self.query_one(".picture-image")
        img.image = image  # type: ignore[attr-defined]
        img.display = image is not None
        self.query_one(".picture-caption", Static).update(caption)


class Histogram(PlotextPlot):
    """A histogram of ``values`` (any unit; ``xlabel`` names it): ``bins`` equal bins from 0 (or the
    least value, when negative) to the largest; ``counts`` and ``edges`` hold what is drawn (a value
    on an inner edge counts in the bin above it, the largest in the last bin)."""

    DEFAULT_CSS = "Histogram { height: 12; }"
    counts: list[int] = []
    edges: list[float] = []

    def show(self, values: Sequence[float], title: str, xlabel: str, bins: int = 20) -> None:
        import numpy as np

        plt = self.plt
        plt.clear_data()
        plt.clear_figure()
        v = np.asarray(values, dtype=float)
        v = v[np.isfinite(v)]
        if len(v):
            hi = float(v.max()) if v.max() > 0 else 1.0
            counts, edges = np.histogram(v, bins=bins, range=(min(0.0, float(v.min())), hi))
            self.counts, self.edges = counts.astype(int).tolist(), edges.tolist()
            plt.bar(((edges[:-1] + edges[1:]) / 2).tolist(), self.counts, width=1.0)
            ticks = edges[::max(1, bins // 4)].tolist()
            plt.xticks(ticks, [f"{t:.3g}" for t in ticks])
        else:
            self.counts, self.edges = [], []
        plt.title(title)
        plt.xlabel(xlabel)
        self.refresh()


__all__ = ["Picture", "Histogram"]
