"""One captured frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Frame:
    """name: file name or device frame label; image: (h, w) or (h, w, 3) BGR array as read;
    focal_mm: EXIF focal length, mm, when the file carries one; path: source file, if any."""

    name: str
    image: np.ndarray
    focal_mm: float | None = None
    path: str | None = None

    @property
    def gray(self) -> np.ndarray:
        """The frame as one channel (BGR converted)."""
        import cv2

        if self.image.ndim == 2:
            return self.image
        return cv2.cvtColor(self.image, cv2.COLOR_BGR2GRAY if self.image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) px."""
        return int(self.image.shape[1]), int(self.image.shape[0])
