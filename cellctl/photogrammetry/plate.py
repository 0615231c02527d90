"""The base plate: a flat board with a 10 cm plan grid and ArUco coded targets at known positions.

Base-plate frame: origin at the plate centre, x and y in the plate plane, z = 0 on the plate,
z up (towards the cameras); all lengths in mm.  A marker's four corners are stored in OpenCV's
ArUco order as seen from above: top-left, top-right, bottom-right, bottom-left, where "top" is
+y and "left" is -x.  ``plate.json`` holds exactly this description.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from cellctl.errors import CaptureError
from cellctl.fsio import atomic_write_text

#: ArUco dictionaries the plate may use (names of ``cv2.aruco`` constants)
DICTIONARIES = ("DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_4X4_1000", "DICT_5X5_50",
                "DICT_5X5_100", "DICT_5X5_250", "DICT_5X5_1000", "DICT_6X6_250", "DICT_7X7_250")


@dataclass
class BasePlate:
    """A base plate with coded targets.

    dictionary: ArUco dictionary name (e.g. ``"DICT_4X4_250"``).
    marker_size: side of each marker's black square, mm.
    markers: id -> (4, 3) corner positions, mm, base-plate frame (z = 0 for markers on the plate).
    grid_pitch: spacing of the plan grid lines, mm.
    size: (width along x, depth along y) of the plate, mm; the plate spans +-size/2 about the origin.
    grid_line_width: printed width of a grid line, mm.
    """

    dictionary: str = "DICT_4X4_250"
    marker_size: float = 60.0
    markers: dict[int, np.ndarray] = field(default_factory=dict)
    grid_pitch: float = 100.0
    size: tuple[float, float] = (800.0, 800.0)
    grid_line_width: float = 1.5

    def marker_ids(self) -> list[int]:
        """Sorted ids of the plate's markers."""
        return sorted(self.markers)

    def corners_array(self, ids: list[int] | None = None) -> np.ndarray:
        """Stacked corners (len(ids)*4, 3) mm of the given (default: all) markers, in id order."""
        ids = self.marker_ids() if ids is None else ids
        return np.concatenate([self.markers[i] for i in ids]).reshape(-1, 3) if ids else np.zeros((0, 3))

    def to_json(self) -> dict:
        """The ``plate.json`` document."""
        return {
            "frame": "base plate: origin at plate centre, z = 0 on the plate, z up; mm",
            "dictionary": self.dictionary,
            "marker_size_mm": self.marker_size,
            "grid_pitch_mm": self.grid_pitch,
            "grid_line_width_mm": self.grid_line_width,
            "size_mm": list(self.size),
            "corner_order": "top-left, top-right, bottom-right, bottom-left (top = +y, left = -x)",
            "markers": {str(i): np.asarray(c, float).round(6).tolist() for i, c in sorted(self.markers.items())},
        }

    @classmethod
    def from_json(cls, doc: dict, where: str = "plate.json") -> "BasePlate":
        """Parse a ``plate.json`` document; CaptureError naming ``where`` if malformed."""
        try:
            markers = {int(k): np.asarray(v, dtype=float).reshape(4, 3) for k, v in doc["markers"].items()}
            plate = cls(dictionary=str(doc["dictionary"]), marker_size=float(doc["marker_size_mm"]),
                        markers=markers, grid_pitch=float(doc.get("grid_pitch_mm", 100.0)),
                        size=tuple(float(s) for s in doc.get("size_mm", (800.0, 800.0))),  # type: ignore[arg-type]
                        grid_line_width=float(doc.get("grid_line_width_mm", 1.5)))
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise CaptureError(f"{where}: not a valid plate description ({type(err).__name__}: {err})") from err
        if plate.dictionary not in DICTIONARIES:
            raise CaptureError(f"{where}: unknown ArUco dictionary {plate.dictionary!r}")
        return plate


def default_plate(size: tuple[float, float] = (800.0, 800.0), pitch: float = 100.0, marker_size: float = 60.0,
                  keep_clear: float = 200.0, dictionary: str = "DICT_4X4_250") -> BasePlate:
    """The cell's standard plate: one marker centred in every grid cell outside the central area.

    size: plate extent mm; pitch: grid pitch mm; marker_size: marker side mm; keep_clear: half-width
    (mm) of the central square left free for the object.  Ids run row by row from the -x,-y corner.
    """
    half = marker_size / 2.0
    xs = np.arange(-size[0] / 2 + pitch / 2, size[0] / 2, pitch)
    ys = np.arange(-size[1] / 2 + pitch / 2, size[1] / 2, pitch)
    markers: dict[int, np.ndarray] = {}
    next_id = 0
    for cy in ys:
        for cx in xs:
            if max(abs(cx), abs(cy)) < keep_clear:
                continue
            markers[next_id] = np.array([[cx - half, cy + half, 0.0], [cx + half, cy + half, 0.0],
                                         [cx + half, cy - half, 0.0], [cx - half, cy - half, 0.0]])
            next_id += 1
    return BasePlate(dictionary=dictionary, marker_size=marker_size, markers=markers, grid_pitch=pitch,
                     size=size)


def save_plate(plate: BasePlate, path: str | os.PathLike[str]) -> None:
    """Write ``plate.json`` atomically."""
    atomic_write_text(path, json.dumps(plate.to_json(), indent=1) + "\n")


def load_plate(path: str | os.PathLike[str]) -> BasePlate:
    """Read ``plate.json``; CaptureError naming the file if missing or malformed."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError as err:
        raise CaptureError(f"{path}: plate description not found") from err
    except (OSError, json.JSONDecodeError) as err:
        raise CaptureError(f"{path}: unreadable plate description ({err})") from err
    return BasePlate.from_json(doc, where=str(path))
