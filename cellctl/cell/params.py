"""Every stage's parameters: their specs, defaults, parsing and validation.

Defaults of the stages that wrap a ``cellctl`` command are read from that command's own parser,
so the job and the command line never disagree. Material parameters (kerf, stretch limit, sheet)
are stage parameters too, but job.toml keeps them in its ``[material]`` table, copied from the
machine profile when the job is made.
"""

from __future__ import annotations

import functools
from typing import Any

from cellctl.cell.types import STAGES, ParamError, ParamSpec

#: parameters stored in job.toml's [material] table rather than [stages.STAGE]
MATERIAL = {"kerf": "cam", "sheet_width": "cam", "sheet_height": "cam", "sheet_origin_x": "cam",
            "sheet_origin_y": "cam", "stretch_limit": "flatten"}


@functools.lru_cache(maxsize=None)
def _cli_defaults(command: str) -> dict[str, Any]:
    """The defaults of ``cellctl COMMAND``'s options, by dest."""
    from cellctl.cli import build_parser

    parser = build_parser(command)
    sub = next(a for a in parser._actions if a.dest == "command")
    cmd = sub.choices[command]  # type: ignore[index]
    return {a.dest: a.default for a in cmd._actions}


def _specs() -> dict[str, list[ParamSpec]]:
    m, f = _cli_defaults("model"), _cli_defaults("flatten")
    from cellctl.commands.flatten import DEFAULT_POINTS_GRID

    grid = f"{DEFAULT_POINTS_GRID[0]}x{DEFAULT_POINTS_GRID[1]}"
    c = _cli_defaults("cam")
    return {
        "import": [
            ParamSpec("min_frames", "int", 3, 1, 10000, help="fewest usable frames (not excluded)"),
        ],
        "calibrate": [
            ParamSpec("min_views", "int", 4, 3, 1000, help="fewest usable board views"),
            ParamSpec("reject", "bool", True, help="reject views whose error stands out"),
        ],
        "reconstruct": [
            ParamSpec("dot_min_contrast", "float", 20.0, 1.0, 255.0, unit="grey levels",
                      help="a dot's peak must stand this far above the local background"),
            ParamSpec("dot_threshold", "float", 0.0, 0.0, 255.0, unit="grey levels",
                      help="segmentation level on the top-hat (0: half the minimum contrast)"),
            ParamSpec("min_views", "int", 3, 2, 1000, help="fewest oriented views"),
            ParamSpec("refine_intrinsics", "str", "", help="intrinsics refined in the adjustment ('all' or fx,k1,...)"),
            ParamSpec("min_points", "int", 12, 4, 10**7, help="fewest reconstructed points to go on"),
        ],
        "model": [
            ParamSpec("smooth", "choice", m["smooth"], choices=("taubin", "laplacian", "none")),
            ParamSpec("smooth_iterations", "int", m["smooth_iterations"], 0, 1000),
            ParamSpec("max_edge_factor", "float", m["max_edge_factor"], 1.0, 100.0,
                      help="drop boundary triangles with an edge above this x the median edge"),
            ParamSpec("min_height", "float", m["min_height"], -1000.0, 1000.0, unit="mm",
                      help="points below this z are base-plate dots"),
            ParamSpec("grid", "str", grid, help="B-spline isoparametric grid NxM"),
            ParamSpec("edge_inset", "float", 0.0, 0.0, 1000.0, unit="mm",
                      help="edge targets' centres this far inside the part's rim (base-plate x, y): the outline "
                           "is derived from them (0: none, the outline is the dots'; JOB/outline.json wins)"),
        ],
        "flatten": [
            ParamSpec("grid", "str", grid, help="B-spline isoparametric grid NxM developed"),
            ParamSpec("angle_weight", "float", f["angle_weight"] or 0.0, 0.0, 1000.0,
                      help="angle term weight (0: automatic per surface, never worse than the start)"),
            ParamSpec("curve_weight", "float", f["curve_weight"], 0.0, 1000.0),
            ParamSpec("max_iter", "int", f["max_iter"], 0, 10000, help="energy minimisation iterations"),
            ParamSpec("tolerance", "float", f["tolerance"], 0.0001, 10.0, unit="mm", help="outline simplification"),
            ParamSpec("stretch_limit", "float", 0.0, 0.0, 99.0, unit="%",
                      help="material stretch limit, reported where exceeded (0: none)"),
        ],
        "cam": [
            ParamSpec("kerf", "float", 0.0, 0.0, 50.0, unit="mm", help="cut width; the path is offset by half"),
            ParamSpec("sheet_width", "float", 0.0, 0.0, 100000.0, unit="mm", help="sheet size X (0: the work area)"),
            ParamSpec("sheet_height", "float", 0.0, 0.0, 100000.0, unit="mm", help="sheet size Y (0: the work area)"),
            ParamSpec("sheet_origin_x", "float", 0.0, -100000.0, 100000.0, unit="mm",
                      help="sheet's front-left corner, work coordinates"),
            ParamSpec("sheet_origin_y", "float", 0.0, -100000.0, 100000.0, unit="mm"),
            ParamSpec("margin", "float", 10.0, 0.0, 1000.0, unit="mm", help="clearance kept from the sheet edge"),
            ParamSpec("rotate", "bool", True, help="turn the pattern 90 degrees when only that fits"),
            ParamSpec("feed", "float", 0.0, 0.0, 100000.0, unit="mm/min", help="cutting feed (0: the profile's)"),
            ParamSpec("lead", "choice", c["lead"], choices=("arc", "line", "none")),
            ParamSpec("lead_length", "float", c["lead_length"], 0.0, 100.0, unit="mm"),
            ParamSpec("tabs", "int", c["tabs"], 0, 100),
        ],
        "cut": [
            ParamSpec("port", "str", "", help="controller URL/port (empty: the profile's)"),
            ParamSpec("status_timeout", "float", 5.0, 0.1, 120.0, unit="s",
                      help="a controller silent this long is not answering"),
            ParamSpec("executed_log", "str", "", help="a simulator's executed-block log, drawn in the report"),
        ],
    }


@functools.lru_cache(maxsize=None)
def all_specs() -> dict[str, tuple[ParamSpec, ...]]:
    specs = _specs()
    assert tuple(specs) == STAGES
    return {k: tuple(v) for k, v in specs.items()}


def spec(stage: str, name: str) -> ParamSpec:
    if stage not in STAGES:
        raise ParamError(stage, name, f"no such stage (stages: {', '.join(STAGES)})")
    for s in all_specs()[stage]:
        if s.name == name:
            return s
    names = ", ".join(s.name for s in all_specs()[stage]) or "none"
    raise ParamError(stage, name, f"no such parameter (this stage has: {names})")


def parse(stage: str, name: str, raw: Any) -> Any:
    """Parse text (or a TOML value) for ``stage.name`` and check it; ParamError with the reason."""
    s = spec(stage, name)
    text = str(raw).strip() if not isinstance(raw, (bool, int, float)) else raw
    try:
        if s.kind == "bool":
            if isinstance(text, bool):
                value: Any = text
            elif str(text).lower() in ("1", "true", "yes", "on"):
                value = True
            elif str(text).lower() in ("0", "false", "no", "off"):
                value = False
            else:
                raise ValueError(f"{raw!r} is not yes/no")
        elif s.kind == "int":
            try:
                num = float(text)
            except ValueError:
                raise ValueError(f"{raw!r} is not a whole number") from None
            if not num.is_integer():
                raise ValueError(f"{raw!r} is not a whole number")
            value = int(num)
        elif s.kind == "float":
            value = float(text)
            if value != value or value in (float("inf"), float("-inf")):
                raise ValueError(f"{raw!r} is not a finite number")
        elif s.kind == "choice":
            value = str(text)
            if value not in s.choices:
                raise ValueError(f"{raw!r} is not one of {', '.join(s.choices)}")
        else:
            value = str(text)
    except (TypeError, ValueError) as err:
        msg = str(err) if "is not" in str(err) else f"{raw!r} is not a {'number' if s.kind == 'float' else s.kind}"
        raise ParamError(stage, name, msg) from None
    if s.kind in ("int", "float"):
        if s.minimum is not None and value < s.minimum:
            raise ParamError(stage, name, f"{value} is below the minimum {s.minimum:g}{' ' + s.unit if s.unit else ''}")
        if s.maximum is not None and value > s.maximum:
            raise ParamError(stage, name, f"{value} is above the maximum {s.maximum:g}{' ' + s.unit if s.unit else ''}")
    if name == "grid":
        from cellctl.commands.flatten import parse_grid
        from cellctl.errors import ConfigError

        try:
            parse_grid(value)
        except ConfigError as err:
            raise ParamError(stage, name, str(err).replace("--grid ", "")) from None
    return value
