"""create_job: a new job folder from a folder of frames, a live camera or a simulated scene."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cellctl.cell import jobfile as J
from cellctl.cell import manifest as M
from cellctl.cell.job import CellJob
from cellctl.errors import CellError, ConfigError
from cellctl.fsio import atomic_write_text

SIM_KEYS = ("views", "seed", "resolution", "calib_views", "dot_pitch", "dot_radius", "spurious", "edge_inset")
#: what the simulator knows of the part that a real capture does not (the true rim), for the stages'
#: key figures; written by ``--sim`` only (stages never import a simulator)
SIM_TRUTH_JSON = "sim-truth.json"



def create_job(path: Path, *, frames: Path | None = None, camera: str | None = None, sim: str | None = None,
               machine: Path | None = None, camera_cal: Path | None = None, grab: int = 24,
               interval_s: float | None = None, sim_options: dict[str, Any] | None = None,
               wait_key: Callable[[int], bool] | None = None, outline: Path | None = None) -> CellJob:
    """Make JOB/ with job.toml, machine.toml, frames/ and frames.json (and camera.json when given).

    ``sim``: render the synthetic scene (``grab`` views; ``sim_options`` any of views, seed,
    resolution [w, h], calib_views, dot_pitch, dot_radius; the dots by default the dense grid of
    :func:`simulators.camera.simulator.dense_dot_grid` for the resolution, as ``cellctl sim camera``). ``camera``: grab ``grab`` frames every
    ``interval_s`` s, or on ``wait_key(k)`` (the CLI's Enter key). ``outline``: the part's outline
    (JSON or CSV, as ``cellctl model --outline``), copied to JOB/outline.json as JSON. Nothing is
    left behind on failure.
    """
    from cellctl.profile import load_profile

    root = Path(path)
    if sum(x is not None for x in (frames, camera, sim)) != 1:
        raise ConfigError("give exactly one source: frames, camera or sim")
    J.check_new_folder(root)
    profile = load_profile(machine)  # refuse a bad profile before anything is written
    if camera_cal is not None and not Path(camera_cal).is_file():
        raise ConfigError(f"{camera_cal}: camera calibration not found")
    part = None
    if outline is not None:
        from cellctl.commands._points import read_outline

        part = read_outline(str(outline)).tolist()       # refused in one line before anything is written
    existed = root.exists()
    try:
        root.mkdir(parents=True, exist_ok=True)
        fdir = root / J.FRAMES
        if frames is not None:
            J.copy_frames(Path(frames), fdir)
            source: dict[str, Any] = {"kind": "frames", "path": str(Path(frames).resolve())}
        elif sim is not None:
            source = _simulate(sim, fdir, grab, sim_options or {})
            atomic_write_text(root / SIM_TRUTH_JSON, _sim_truth(sim, source))
        else:
            source = _grab(str(camera), fdir, grab, interval_s, wait_key)
        if machine is not None:
            shutil.copyfile(machine, root / J.MACHINE_TOML)
        else:
            from importlib import resources

            atomic_write_text(root / J.MACHINE_TOML, resources.files("cellctl.profiles").joinpath("default.toml").read_text())
        if camera_cal is not None:
            shutil.copyfile(camera_cal, root / J.CAMERA_JSON)
            source["camera_cal"] = str(Path(camera_cal).resolve())
        import json

        if part is not None:
            atomic_write_text(root / J.OUTLINE_JSON, json.dumps({"units": "mm, base-plate x y", "outline": part}) + "\n")
            source["outline"] = str(Path(outline).resolve())  # type: ignore[arg-type]

        atomic_write_text(root / J.FRAMES_JSON, json.dumps(J.index_frames(root), indent=1) + "\n")
        doc = J.default_document(profile, source)
        if source["kind"] == "sim":                    # the model stage knows the simulated part's targets
            doc["stages"]["model"]["edge_inset"] = float(source["edge_inset"])
        J.write_job_toml(root, doc)
        M.save(root, {"version": 1, "stages": {}})
    except BaseException:
        if existed:
            for p in root.iterdir():
                shutil.rmtree(p) if p.is_dir() else p.unlink()
        else:
            shutil.rmtree(root, ignore_errors=True)
        raise
    return CellJob(root)


def _simulate(scene: str, out: Path, views: int, opts: dict[str, Any]) -> dict[str, Any]:
    from simulators.camera.scenes import SCENES
    from simulators.camera.simulator import SimSettings, dense_dot_grid, edge_inset_for, simulate

    if scene not in SCENES:
        raise ConfigError(f"--sim {scene}: no such scene (scenes: {', '.join(sorted(SCENES))})")
    unknown = set(opts) - set(SIM_KEYS)
    if unknown:
        raise ConfigError(f"sim options: unknown {', '.join(sorted(unknown))}")
    base = SimSettings()                       # the simulator's own defaults, written into job.toml
    settings = {**{k: getattr(base, k) for k in SIM_KEYS}, "views": views, **opts}
    # the projected grid a new user gets: the dense default for the camera's resolution, as
    # `cellctl sim camera` projects it (SimSettings' 50 mm grid leaves the surface between the dots
    # unmeasured); a given dot_pitch keeps its own radius unless dot_radius is given too
    pitch, radius = dense_dot_grid(tuple(settings["resolution"]), opts.get("dot_pitch"))
    settings["dot_pitch"], settings["dot_radius"] = pitch, opts.get("dot_radius", radius)
    # edge targets on the rim by default, as `cellctl sim camera` sticks them (0: none)
    settings["edge_inset"] = float(opts["edge_inset"] if opts.get("edge_inset") is not None
                                   else edge_inset_for(settings["dot_radius"]))
    if settings["edge_inset"] < 0:
        raise ConfigError(f"sim option edge_inset {settings['edge_inset']}: give 0 (none) or an inset, mm")
    sim = SimSettings(scene=scene, views=int(settings["views"]), seed=int(settings["seed"]),
                      resolution=tuple(settings["resolution"]), calib_views=int(settings["calib_views"]),
                      edge_targets=settings["edge_inset"] > 0, edge_inset=settings["edge_inset"] or None,
                      **{k: float(settings[k]) for k in ("dot_pitch", "dot_radius", "spurious")})
    simulate(out, sim)
    return {"kind": "sim", "scene": scene, **{k: v if not isinstance(v, tuple) else list(v) for k, v in settings.items()}}


def _sim_truth(scene: str, source: dict[str, Any]) -> str:
    """JOB/sim-truth.json: the simulated part's true rim (closed polygon, base-plate x, y mm) and
    its edge targets' inset, as JSON text."""
    import json

    from simulators.camera.edge_targets import rim_polygon
    from simulators.camera.scenes import make_scene

    rim = rim_polygon(make_scene(scene), 800)
    return json.dumps({"units": "mm, base-plate x y", "scene": scene, "edge_inset_mm": source["edge_inset"],
                       "rim": rim.round(4).tolist()}) + "\n"


def _grab(source: str, out: Path, count: int, interval_s: float | None,
          wait_key: Callable[[int], bool] | None) -> dict[str, Any]:
    from cellctl.cell.grabbing import write_grabs

    n = len(write_grabs(source, out, count, interval_s=interval_s, wait_key=wait_key))
    if n == 0:
        raise CellError(f"{source}: no frame grabbed")
    return {"kind": "camera", "source": source, "grabbed": n,
            **({"interval_s": interval_s} if interval_s is not None else {"trigger": "key"})}
