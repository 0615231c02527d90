"""The stage graph, as data: what each stage reads, which job inputs it depends on, what it writes.

A stage's outputs live in ``JOB/<stage>/``; the paths below are relative to the job folder. A
stage runs after the stages it ``needs``; its hash covers only the artefacts it ``reads`` (so a
rerun upstream stage whose artefact came out byte-identical leaves it fresh).
``inputs`` names the job-level inputs whose content goes into the stage's hash: ``frames``
(the frame index and the exclusions), ``camera_cal`` (a supplied camera.json), ``machine``
(the copied machine profile), ``outline`` (the part's outline JOB/outline.json, when given). The steps themselves are in :mod:`cellctl.cell.steps`.
"""

from __future__ import annotations

from dataclasses import dataclass

from cellctl.cell.types import STAGES


@dataclass(frozen=True)
class Stage:
    name: str
    needs: tuple[str, ...]              # upstream stages whose outputs it reads
    inputs: tuple[str, ...]             # job-level inputs (see module doc)
    outputs: dict[str, str]             # artefact name -> path relative to the job folder
    reads: tuple[str, ...] = ()         # the upstream artefacts it reads (their hashes go into its own)


GRAPH: dict[str, Stage] = {s.name: s for s in (
    Stage("import", (), ("frames",), {"index": "import/frames.json"}),
    Stage("calibrate", ("import",), ("frames", "camera_cal"), {"camera": "calibrate/camera.json"},
          reads=("import/frames.json",)),
    Stage("reconstruct", ("import", "calibrate"), ("frames",),
          {"points": "reconstruct/points.ply", "report": "reconstruct/report.json",
           "detections": "reconstruct/detections.json", "poses": "reconstruct/poses.json"},
          reads=("import/frames.json", "calibrate/camera.json")),
    Stage("model", ("reconstruct",), ("outline",),
          {"mesh": "model/mesh.ply", "grid": "model/grid.obj", "surface": "model/surface.json",
           "report": "model/model.json", "picture": "model/model.png"}, reads=("reconstruct/points.ply",)),
    # flatten develops the model's fitted surface, so the model's parameters reach the pattern
    Stage("flatten", ("model",), (),
          {"pattern": "flatten/pattern.dxf", "report": "flatten/flatten.json", "map": "flatten/distortion.png",
           "flat_mesh": "flatten/flat.obj"}, reads=("model/surface.json",)),
    Stage("cam", ("flatten",), ("machine",),
          {"placed": "cam/placed.dxf", "program": "cam/pattern.nc", "preview": "cam/pattern.svg",
           "picture": "cam/pattern.png", "report": "cam/cam.json"}, reads=("flatten/pattern.dxf",)),
    Stage("cut", ("cam",), ("machine",),
          {"dry_run": "cut/dry-run.json", "report": "cut/stream.json", "positions": "cut/positions.jsonl"},
          reads=("cam/pattern.nc",)),
)}
assert tuple(GRAPH) == STAGES


def downstream(stage: str) -> list[str]:
    """``stage`` and every stage after it that depends on it, directly or not (graph order)."""
    hit = {stage}
    for name in STAGES[STAGES.index(stage) + 1:]:
        if hit & set(GRAPH[name].needs):
            hit.add(name)
    return [s for s in STAGES if s in hit]
