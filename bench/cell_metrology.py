"""Benchmark: does the part fit? The whole chain on the synthetic scenes against their truth.

Per scene: ``cellctl sim camera`` (default capture: 24 views, the default dense dot grid) ->
``cellctl calibrate`` on the capture's ChArUco frames (or the true camera with --true-camera) ->
``cellctl reconstruct`` -> ``cellctl model`` (Delaunay mesh, the B-spline grid, the surface model
SURFACE.json; twice: of the measured region alone, and continued to the part's outline given by the
operator, ``--outline``) -> ``cellctl flatten SURFACE.json`` (each) -> ``cellctl cam --kerf K`` -> ``cellctl stream`` to the GRBL simulator (its executed-block
log). Figures against the truth (``simulators/camera/truth_geometry``):

* surface: distance of the model surface (the fitted B-spline, sampled every 1 mm inside the measured
  region = the outline of the reconstructed dots) to the true surface, max and RMS (goal 0.05 mm);
  also the reconstructed dots' own distance and the 40x40 grid's facets (``cellctl model --grid``);
* surface continued to the outline: the same distance over the whole part, and in the band between
  the outer dots and the outline alone (extrapolated);
* reach: how far the pattern's outline stays inside the part's true outline (distance in x, y from the
  rim to the outline, max / mean, and the area covered), without and with the operator's outline;
* development (cylinder, cone): the flattened grid nodes inside the outline against the exact
  development of the true surface after a rigid alignment, max deviation (goal 0.05 mm), and the cut
  outline against the developed true rim;
* cut path: every point of the executed path (feed moves of the executed-block log; arcs sampled
  with the program's centres, chords within 0.1 um) against the pattern outline offset by half the kerf, both ways (goal
  0.01 mm).
Writes bench/results/cell_metrology.json.

With edge targets (``--edge-inset``, default 3 mm, as ``cellctl sim camera``): a third model, the
outline derived from the reconstructed edge targets (``cellctl model --edge-inset``), with its reach,
surface and development figures; the cut path is then that pattern's.

Run: .venv/bin/python bench/cell_metrology.py [--scenes cylinder,cone,saddle] [--views 24] [--kerf 0.4]
     [--cam-tolerance 0.01] [--resolution 3072x2048] [--edge-inset 3] [--true-camera] [--keep DIR] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import numpy as np
import shapely

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cellctl.fsio import atomic_write_text  # noqa: E402
from cellctl.flatten.bspline import sample_inside  # noqa: E402
from cellctl.flatten.meshio import load_geometry  # noqa: E402
from cellctl.flatten.surface import drop_few_view_points, drop_plate_points, rim_points  # noqa: E402
from cellctl.flatten.surface_pattern import flatten_surface  # noqa: E402
from simulators.camera.scenes import make_scene  # noqa: E402
from simulators.camera.truth_geometry import develop, outline, rigid_align, surface_distance  # noqa: E402

PY = sys.executable
PROFILES = resources.files("cellctl.profiles")
TABLE = str(PROFILES.joinpath("knife-table.toml"))
TABLE_SETTINGS = str(PROFILES.joinpath("knife-table.grbl"))
GRID = (40, 40)


def cellctl(*args: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([PY, "-m", "cellctl.cli", *args], capture_output=True, text=True, env=env, cwd=ROOT)
    if out.returncode != 0:
        raise SystemExit(f"cellctl {' '.join(args)}: exit {out.returncode}\n{out.stderr[-2000:]}")
    return out.stdout


def measured_region_uv(fl) -> np.ndarray:
    """The measured region in the surface's parameter plane: the outline of the outer dots."""
    return fl.surface.frame.to_plane(fl.outline_3d)[:, :2]


def surface_figures(scene, fl, points: np.ndarray, grid_obj: Path) -> dict:
    samples = sample_inside(fl.surface, measured_region_uv(fl), 1.0)
    d = surface_distance(scene, samples)
    dp = surface_distance(scene, points)
    import trimesh

    g = trimesh.load(grid_obj, process=False)
    # the grid's facets: points on every triangle (centroids and edge midpoints) inside the region
    tri = np.asarray(g.vertices)[np.asarray(g.faces)]
    probe = np.concatenate([tri.mean(1), (tri[:, 0] + tri[:, 1]) / 2, (tri[:, 1] + tri[:, 2]) / 2])
    inside = shapely.contains_xy(shapely.Polygon(fl.outline_3d[:, :2]), probe[:, 0], probe[:, 1])
    dg = surface_distance(scene, probe[inside])
    return {"model_max_mm": float(np.abs(d).max()), "model_rms_mm": float(np.sqrt(np.mean(d ** 2))),
            "model_samples": int(len(d)), "dots_max_mm": float(np.abs(dp).max()),
            "dots_rms_mm": float(np.sqrt(np.mean(dp ** 2))), "dots": int(len(points)),
            "grid_40x40_facets_max_mm": float(np.abs(dg).max()), "bspline_coef": list(fl.surface.coef.shape)}


def outline_surface_figures(scene, fl, fl_measured) -> dict:
    """The surface continued to the part's outline: distance to the true surface over the whole
    outline (1 mm samples) and in the band beyond the measured region alone."""
    samples = sample_inside(fl.surface, fl.surface.frame.to_plane(fl.outline_3d)[:, :2], 1.0)
    d = surface_distance(scene, samples)
    region = shapely.Polygon(fl_measured.outline_3d[:, :2]).buffer(0)
    band = ~shapely.contains_xy(region, samples[:, 0], samples[:, 1])
    return {"max_mm": float(np.abs(d).max()), "rms_mm": float(np.sqrt(np.mean(d ** 2))),
            "band_max_mm": float(np.abs(d[band]).max()) if band.any() else 0.0,
            "inside_max_mm": float(np.abs(d[~band]).max()), "bspline_coef": list(fl.surface.coef.shape)}


def reach_figures(scene, fl) -> dict:
    rim = outline(scene, 800)
    part = shapely.Polygon(rim)
    pat = shapely.Polygon(fl.outline_3d[:, :2]).buffer(0)
    gap = shapely.distance(shapely.points(rim), pat.exterior)
    return {"rim_gap_max_mm": float(gap.max()), "rim_gap_mean_mm": float(gap.mean()),
            "area_covered_pct": float(pat.intersection(part).area / part.area * 100),
            "area_outside_part_mm2": float(pat.difference(part).area)}


def target_figures(scene, truth: dict, points_ply: Path, fl) -> dict:
    """The edge targets as reconstructed (nearest point within 0.5 mm of each true target): found,
    their distance to the true surface and views; the derived outline (on the model surface, x, y)
    against the true rim."""
    from scipy.spatial import cKDTree

    from cellctl.photogrammetry.report import read_ply_points

    true = np.asarray(truth["dots"], float)[truth["edge_targets"]["ids"]]
    p, cols = read_ply_points(points_ply)
    d, i = cKDTree(p).query(true)
    ok = d < 0.5
    off = surface_distance(scene, p[i[ok]])
    rim = shapely.Polygon(outline(scene, 800)).exterior
    to_rim = shapely.distance(shapely.points(fl.outline_3d[:, :2]), rim)
    return {"found": int(ok.sum()), "position_error_max_mm": float(d[ok].max()),
            "off_surface_max_mm": float(np.abs(off).max()), "views_min": int(cols["n_views"][i[ok]].min()),
            "views_median": float(np.median(cols["n_views"][i[ok]])),
            "outline_to_rim_max_mm": float(to_rim.max()), "outline_to_rim_mean_mm": float(to_rim.mean())}


def development_figures(scene, fl) -> dict:
    """Grid nodes inside the pattern outline vs the exact development of the true surface."""
    nodes = fl.vertices
    poly = shapely.Polygon(fl.outline_3d[:, :2]).buffer(-1e-6)
    inside = shapely.contains_xy(poly, nodes[:, 0], nodes[:, 1])
    truth = develop(scene, nodes[inside])
    moved, mirrored = rigid_align(fl.flat[inside], truth)
    dev = np.linalg.norm(moved - truth, axis=1)
    # the cut outline against the developed outline points, with the nodes' alignment
    a = fl.flat[inside] * (np.array([1.0, -1.0]) if mirrored else 1.0)
    ca, cb = a.mean(0), truth.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (truth - cb))
    rot = u @ np.diag([1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    out2d = ((fl.outline * (np.array([1.0, -1.0]) if mirrored else 1.0)) - ca) @ rot + cb
    out_dev = np.linalg.norm(out2d - develop(scene, fl.outline_3d), axis=1)
    return {"nodes": int(inside.sum()), "nodes_max_mm": float(dev.max()), "nodes_rms_mm": float(np.sqrt(np.mean(dev ** 2))),
            "outline_max_mm": float(out_dev.max()), "mirrored": bool(mirrored)}


def dxf_cut_outline(path: Path) -> np.ndarray:
    import ezdxf

    doc = ezdxf.readfile(str(path))
    polys = [np.array([(p[0], p[1]) for p in e.get_points("xy")]) for e in doc.modelspace().query("LWPOLYLINE")
             if e.dxf.layer.upper() == "CUT"]
    return max(polys, key=len)


def executed_path(log: Path, program: Path, origin: tuple[float, float, float]) -> np.ndarray:
    """Feed-move points (n, 2) mm in work coordinates: the executed-block log's G1 blocks and arcs
    (arc centres from the program's blocks, matched in order; start and end from the log)."""
    from cellctl.gcode import Interpreter, clean_line
    from cellctl.gcode.arcs import arc_sweep

    recs = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    moves = [r for r in recs if r["mode"] in ("G0", "G1", "G2", "G3")]
    interp = Interpreter(position=origin, wcs={"G54": origin})
    blocks = []
    for number, raw in enumerate(program.read_text().splitlines(), 1):
        line = clean_line(raw)
        if line:
            blocks += [b for b in interp.execute(line, number) if b.kind in ("rapid", "line", "arc")]
    moves = moves[-len(blocks):]
    pts = []
    for r, b in zip(moves, blocks):
        s, e = np.array(r["start"]), np.array(r["end"])
        if r["feed"] <= 0 or abs(s[2] - e[2]) > 1e-9 or e[2] - origin[2] > 0:
            continue                      # rapids, plunges, moves above the sheet
        assert np.allclose(e, b.end, atol=0.002), (r, b)
        if r["mode"] == "G1":
            n = max(2, int(np.ceil(np.linalg.norm(e - s) / 0.2)) + 1)
            pts.append(s[:2] + np.linspace(0, 1, n)[:, None] * (e - s)[:2])
        else:
            c = np.array(b.center)
            sweep = arc_sweep(tuple(s), tuple(e), tuple(c), "G17", r["mode"] == "G2")
            r0 = s[:2] - c[:2]
            rad = float(np.linalg.norm(r0))
            step = 2 * np.arccos(max(-1.0, 1 - 1e-4 / rad)) if rad > 1e-4 else np.pi  # chords within 0.1 um
            n = max(2, int(np.ceil(abs(sweep) * rad / 0.2)) + 1, int(np.ceil(abs(sweep) / step)) + 1)
            t = np.linspace(0, sweep, n)
            pts.append(c[:2] + np.column_stack([r0[0] * np.cos(t) - r0[1] * np.sin(t),
                                                 r0[0] * np.sin(t) + r0[1] * np.cos(t)]))
    return np.vstack(pts) - np.array(origin[:2])


def cut_figures(work: Path, dxf: Path, kerf: float, tolerance: float) -> dict:
    from cellctl.profile import load_profile

    nc = work / "pattern.nc"
    cellctl("cam", str(dxf), "-o", str(nc), "--machine", TABLE, "--layers", "CUT", "--kerf", str(kerf),
            "--lead", "none", "--tolerance", str(tolerance), "--report", str(work / "cam.json"))
    tty, log = work / "grbl.tty", work / "grbl-executed.jsonl"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    sim = subprocess.Popen([PY, "-m", "cellctl.cli", "sim", "grbl", "--link", str(tty), "--time-scale", "50",
                            "--settings", TABLE_SETTINGS, "--executed-log", str(log)], env=env, cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(400):
            if tty.exists():
                break
            time.sleep(0.05)
        origin = load_profile(TABLE).work_origin
        cellctl("machine", "jog", "--port", str(tty), "--machine", TABLE, "-x", str(origin[0]), "-y", str(origin[1]),
                "-z", str(origin[2]), "--feed", "12000")
        cellctl("machine", "zero", "--port", str(tty), "--machine", TABLE)
        cellctl("stream", str(nc), "--port", str(tty), "--machine", TABLE, "--quiet", "--report", str(work / "stream.json"))
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=20)
    path = executed_path(log, nc, tuple(origin))
    ring = shapely.Polygon(dxf_cut_outline(dxf)).buffer(kerf / 2, quad_segs=64).exterior
    d_path = shapely.distance(shapely.points(path), ring)
    ring_pts = np.asarray(ring.segmentize(0.2).coords)
    d_ring = shapely.distance(shapely.points(ring_pts), shapely.LineString(path))
    return {"kerf_mm": kerf, "cam_tolerance_mm": tolerance, "executed_points": int(len(path)), "path_to_offset_max_mm": float(d_path.max()),
            "offset_to_path_max_mm": float(d_ring.max())}


def run_scene(name: str, args: argparse.Namespace, work: Path) -> dict:
    scene = make_scene(name)
    frames, model = work / "frames", work / "model"
    t0 = time.perf_counter()
    cellctl("sim", "camera", "--scene", name, "--views", str(args.views), "--seed", str(args.seed), "-o", str(frames),
            "--calib-views", "0" if args.true_camera else "12", "--edge-inset", str(args.edge_inset),
            "--resolution", args.resolution)
    times = {"render_s": time.perf_counter() - t0}
    cam = work / "camera.json"
    if args.true_camera:
        truth = json.loads((frames / "truth.json").read_text())
        atomic_write_text(cam, json.dumps({"K": truth["K"], "dist": truth["dist"], "image_size": truth["image_size"]}))
    else:
        cellctl("calibrate", str(frames / "calibration"), "-o", str(cam), "--pattern", "charuco")
    t0 = time.perf_counter()
    cellctl("reconstruct", str(frames), "--camera", str(cam), "-o", str(model), "--jobs", str(args.jobs))
    times["reconstruct_s"] = time.perf_counter() - t0
    recon = json.loads((model / "report.json").read_text())
    rim = outline(scene, 400)
    atomic_write_text(work / "outline.json", json.dumps({"outline": rim.round(4).tolist()}))
    # as the job does: `cellctl model` writes the surface model, `cellctl flatten` develops it
    cellctl("model", str(model), "-o", str(work / "surface.ply"), "--grid", f"{GRID[0]}x{GRID[1]}",
            "--grid-out", str(work / "grid.obj"), "--surface-out", str(work / "surface_measured.json"))
    cellctl("model", str(model), "-o", str(work / "surface.ply"), "--outline", str(work / "outline.json"),
            "--surface-out", str(work / "surface_outline.json"))
    cellctl("flatten", str(work / "surface_measured.json"), "-o", str(work / "pattern_measured.dxf"),
            "--report", str(work / "flatten_measured.json"))
    cellctl("flatten", str(work / "surface_outline.json"), "-o", str(work / "pattern.dxf"),
            "--report", str(work / "flatten.json"))
    inset = args.edge_inset
    if inset > 0:                       # the outline from the edge targets (the job's default on --sim)
        cellctl("model", str(model), "-o", str(work / "surface.ply"), "--edge-inset", str(inset),
                "--surface-out", str(work / "surface_edge.json"))
        cellctl("flatten", str(work / "surface_edge.json"), "-o", str(work / "pattern_edge.dxf"),
                "--report", str(work / "flatten_edge.json"))
    # the same flattenings in memory, for the figures (the CLI's path: plate dots dropped, points ->
    # B-spline -> 40x40 grid)
    loaded = load_geometry(str(model))
    # as `cellctl model` does: without --edge-inset the few-view filter applies to every point; with
    # it the edge targets (the outermost row) stay in
    pts, _ = drop_few_view_points(str(loaded.path), loaded.vertices)
    pts, _ = drop_plate_points(pts, 0.5)
    fl_measured = flatten_surface(pts, None, GRID)
    fl = flatten_surface(pts, None, GRID, outline_xy=rim)
    if inset > 0:
        exempt = rim_points(loaded.vertices, 0.5)
        pts_edge, _ = drop_few_view_points(str(loaded.path), loaded.vertices, None, exempt)
        pts_edge, _ = drop_plate_points(pts_edge, 0.5)
    row = {"scene": name, "developable": scene.developable,
           "reconstruction": {"points": recon["truth"]["matched"], "error_mean_mm": recon["truth"]["error_mm"]["mean_3d"],
                              "error_max_mm": recon["truth"]["error_mm"]["max_3d"]},
           "surface": surface_figures(scene, fl_measured, pts, work / "grid.obj"),
           "surface_with_outline": outline_surface_figures(scene, fl, fl_measured),
           "reach_measured": reach_figures(scene, fl_measured), "reach_with_outline": reach_figures(scene, fl),
           "times": times}
    if scene.developable:
        row["development_measured"] = development_figures(scene, fl_measured)
        row["development_with_outline"] = development_figures(scene, fl)
    if inset > 0:
        fl_edge = flatten_surface(pts_edge, None, GRID, edge_inset=inset)
        truth = json.loads((frames / "truth.json").read_text())
        row["edge_targets"] = {"inset_mm": inset, "placed": len(truth["edge_targets"]["ids"]),
                               "in_model": fl_edge.fit.get("edge_targets"),
                               "dropped_off_row": fl_edge.fit.get("edge_targets_dropped"),
                               **target_figures(scene, truth, loaded.path, fl_edge)}
        row["surface_edge_targets"] = outline_surface_figures(scene, fl_edge, fl_measured)
        row["reach_edge_targets"] = reach_figures(scene, fl_edge)
        if scene.developable:
            row["development_edge_targets"] = development_figures(scene, fl_edge)
    row["cut"] = cut_figures(work, work / ("pattern_edge.dxf" if inset > 0 else "pattern.dxf"), args.kerf,
                             args.cam_tolerance)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="cylinder,cone,saddle,sphere,sculpture")
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--kerf", type=float, default=0.4)
    ap.add_argument("--cam-tolerance", type=float, default=0.01,
                    help="cellctl cam --tolerance (default: cam's own default, 0.01)")
    ap.add_argument("--resolution", default="3072x2048", help="sim camera --resolution WxH (1536x1024: give "
                    "--edge-inset 5, twice the 2.5 mm targets' radius there)")
    ap.add_argument("--edge-inset", type=float, default=3.0,
                    help="edge targets on the rim, centres MM inside it (sim camera --edge-inset; 0: none)")
    ap.add_argument("--true-camera", action="store_true", help="the simulator's camera instead of cellctl calibrate")
    ap.add_argument("--keep", type=Path, help="keep the work folders here")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "cell_metrology.json")
    args = ap.parse_args()
    rows = []
    base = args.keep or Path(tempfile.mkdtemp(prefix="cell_metrology_"))
    for name in args.scenes.split(","):
        load = os.getloadavg()[0]
        work = base / name
        work.mkdir(parents=True, exist_ok=True)
        row = run_scene(name, args, work)
        row["loadavg"] = [load, os.getloadavg()[0]]
        rows.append(row)
        s, rm, ro, c = row["surface"], row["reach_measured"], row["reach_with_outline"], row["cut"]
        print(f"{name}: dots {s['dots']} (max {s['dots_max_mm']:.4f} mm off the true surface); model surface max "
              f"{s['model_max_mm']:.4f} rms {s['model_rms_mm']:.4f} mm (B-spline {s['bspline_coef']}; 40x40 grid facets "
              f"{s['grid_40x40_facets_max_mm']:.3f} mm)", flush=True)
        so = row["surface_with_outline"]
        print(f"  surface continued to the outline: max {so['max_mm']:.4f} rms {so['rms_mm']:.4f} mm (beyond the dots "
              f"{so['band_max_mm']:.4f}, inside {so['inside_max_mm']:.4f}; B-spline {so['bspline_coef']})", flush=True)
        print(f"  reach: measured only - rim gap max {rm['rim_gap_max_mm']:.2f} mean {rm['rim_gap_mean_mm']:.2f} mm, "
              f"{rm['area_covered_pct']:.2f} % of the part; with the outline - gap max {ro['rim_gap_max_mm']:.3f} mm, "
              f"{ro['area_covered_pct']:.2f} %", flush=True)
        if "edge_targets" in row:
            e, se, re_ = row["edge_targets"], row["surface_edge_targets"], row["reach_edge_targets"]
            print(f"  edge targets ({e['inset_mm']} mm inset): {e['found']} of {e['placed']} reconstructed (max "
                  f"{e['off_surface_max_mm']:.4f} mm off the surface, views min {e['views_min']}), {e['in_model']} on the "
                  f"model's rim; derived outline to the true rim max {e['outline_to_rim_max_mm']:.4f} mm; surface max "
                  f"{se['max_mm']:.4f} (beyond the dots {se['band_max_mm']:.4f}); reach gap max {re_['rim_gap_max_mm']:.3f} "
                  f"mm, {re_['area_covered_pct']:.2f} % of the part", flush=True)
        for key in ("development_measured", "development_with_outline", "development_edge_targets"):
            if key in row:
                d = row[key]
                print(f"  {key}: nodes max {d['nodes_max_mm']:.4f} rms {d['nodes_rms_mm']:.4f} mm, outline max "
                      f"{d['outline_max_mm']:.4f} mm", flush=True)
        print(f"  cut (kerf {c['kerf_mm']} mm): executed path to offset outline max {c['path_to_offset_max_mm']:.4f} mm, "
              f"offset outline to path max {c['offset_to_path_max_mm']:.4f} mm; load {row['loadavg']}", flush=True)
        doc = {"views": args.views, "resolution": args.resolution,
               "camera": "truth" if args.true_camera else "cellctl calibrate", "grid": list(GRID),
               "rows": rows, "goals_mm": {"surface": 0.05, "development": 0.05, "cut_path": 0.01}}
        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out, json.dumps(doc, indent=1) + "\n")     # after every scene
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
