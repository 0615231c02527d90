"""The one object of named tolerances used by the CAM stage (all lengths mm)."""

from __future__ import annotations

from dataclasses import dataclass

from cellctl.errors import ConfigError


@dataclass(frozen=True)
class Tolerances:
    """Named tolerances, mm.

    gap:       endpoints closer than this are the same node when chaining contours.
    chord:     max distance between a curve (spline, ellipse) and the biarcs or chords that replace it.
    arc_fit:   max distance between an offset polyline and the lines/arcs refitted to it.
    duplicate: segments whose geometry agrees within this are one segment (cut once).
    """

    gap: float = 0.01
    chord: float = 0.01
    arc_fit: float = 0.005
    duplicate: float = 0.001

    def __post_init__(self) -> None:
        for name in ("gap", "chord", "arc_fit", "duplicate"):
            value = getattr(self, name)
            if not value > 0:
                raise ConfigError(f"tolerance {name} must be > 0 mm, got {value}")


__all__ = ["Tolerances"]
