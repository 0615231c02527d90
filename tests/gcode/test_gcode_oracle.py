"""Our interpreter against an independent one: LinuxCNC's rs274 (tests/gcode/rs274.py).

Random programs within Grbl's G-code subset, the CAM output of every shared DXF and the test
programs of the suite go through both; every motion must have the same kind, end point, arc centre
and direction, and feed (mm/min, inverse time converted over the path) within 0.001 mm — plus, for the values
rs274 computes itself, its print rounding (see ``computed_tolerance``).
Missing rs274: a skip with the reason outside CI, a failure under CI (``make oracle`` installs it).
"""

from __future__ import annotations

import ast
import math
import random
from pathlib import Path

import pytest

from cellctl.cam import CamOptions, plan_job
from cellctl.errors import GeometryError
from cellctl.gcode import PLANE_AXES, Block, Interpreter, clean_line
from cellctl.profile import load_profile

from .rs274 import MM_PER_INCH, Move, oracle_moves, require_rs274

TESTS = Path(__file__).resolve().parents[1]
DXF = TESTS / "data" / "dxf"
TOL_MM = 0.001


@pytest.fixture(autouse=True)
def _oracle() -> None:
    require_rs274()


def our_moves(program: list[str]) -> list[Block]:
    it = Interpreter()
    out: list[Block] = []
    for n, raw in enumerate(program, 1):
        line = clean_line(raw)
        if line:
            out += [b for b in it.execute(line, n) if b.is_motion]
    return [b for b in out if b.kind == "arc" or math.dist(b.start, b.end) > 1e-7]


def computed_tolerance(program: list[str]) -> float:
    """For values rs274 computes itself (R-format arc centres, G93 feeds converted to per minute):
    0.001 mm plus half its last printed digit, 0.00005 mm in G21, 0.00127 mm in G20. End points are
    the program's own numbers (4 decimals) and offsets: compared at 0.001 mm."""
    inch = any("G20" in clean_line(ln) for ln in program)
    return TOL_MM + 0.5e-4 * (MM_PER_INCH if inch else 1.0)


def compare(program: list[str]) -> int:
    """Assert both interpreters make the same motions; return how many were compared."""
    return same_motions(program, our_moves(program), oracle_moves(program))


def same_motions(program: list[str], ours: list[Block], theirs: list[Move]) -> int:
    tol, tol_c = TOL_MM, computed_tolerance(program)
    assert len(ours) == len(theirs), f"{len(ours)} motions here, {len(theirs)} in rs274"
    for k, (b, m) in enumerate(zip(ours, theirs)):
        where = f"motion {k} (our line {b.line}: {program[b.line - 1]!r}): ours {b}, rs274 {m}"
        assert b.kind == m.kind, where
        assert max(abs(p - q) for p, q in zip(b.end, m.end)) <= tol, where
        assert abs(b.feed - m.feed) <= tol_c, where
        if b.kind == "arc":
            assert b.center is not None and m.center is not None
            a0, a1, _ = PLANE_AXES[b.plane]
            assert b.plane == m.plane, where
            assert max(abs(b.center[a0] - m.center[a0]), abs(b.center[a1] - m.center[a1])) <= tol_c, where
            assert (b.mode == "G3") == (m.turn > 0), where
    return len(ours)


# ---------------------------------------------------------------- random programs in Grbl's subset
def _num(v: float) -> str:
    return f"{v:.4f}".rstrip("0").rstrip(".") if abs(v) >= 5e-5 else "0"


def random_program(seed: int, n: int = 80) -> list[str]:
    """A valid program: units fixed at the start, G90/G91, planes, lines, IJK and R arcs (helical too),
    full circles, G93/G94 feeds, G92, G10 L2/L20, G54..G59, G43.1/G49, G53, G28/G30 (+ .1), G4, M3-M9.

    The project's interpreter only tells the generator where the tool stands (work coordinates) so that
    arcs close; what the program means is judged by rs274.
    """
    rnd = random.Random(seed)
    units = rnd.choice(["G20", "G21"])
    u = MM_PER_INCH if units == "G20" else 1.0
    prog = [f"{units} G90 G94 G17", f"F{rnd.randint(100, 3000) / u:.2f}"]
    it = Interpreter()
    for ln in prog:
        it.execute(clean_line(ln), 0)
    inverse = False

    def work() -> tuple[float, float, float]:
        return tuple(v / u for v in it.work_position())  # type: ignore[return-value]

    def feed_word() -> str:
        """G93: an F (1/min) on every feed move; G94: now and then a new F (units/min)."""
        if inverse:
            return f"F{rnd.uniform(0.5, 60):.2f}"
        return f"F{rnd.randint(50, 5000) / u:.2f}" if rnd.random() < 0.3 else ""

    def target() -> str:
        """Random axis words (absolute or incremental, as the distance mode reads them)."""
        return "".join(f"{a}{_num(round(rnd.uniform(-60, 60) / u, 4))}" for a in "XYZ" if rnd.random() < 0.7)

    while len(prog) < n:
        pos = work()
        r = rnd.random()
        line = ""
        if r < 0.22:
            g = rnd.choice(["G0", "G1"])
            line = f"{g}{target()}" + (feed_word() if g == "G1" else "")
        elif r < 0.50:
            plane = it.state.plane
            a0, a1, al = PLANE_AXES[plane]
            names = "XYZ"
            cw = rnd.random() < 0.5
            rad = rnd.uniform(0.5, 40) / u
            incremental = it.state.distance == "G91"
            end = list(pos)
            if rnd.random() < 0.6:                                     # IJK: centre offset from the start
                t0 = rnd.uniform(0, 2 * math.pi)
                sweep = rnd.uniform(0.05, 2 * math.pi - 0.05)
                if not inverse and rnd.random() < 0.3:
                    # a full circle; not in G93, where rs274 floors a full circle's feed at 0.1/min
                    # when float noise (after an offset change) makes it take the length as ~0
                    sweep = 0.0
                off = [round(-rad * math.cos(t0), 4), round(-rad * math.sin(t0), 4)]
                c = (pos[a0] + off[0], pos[a1] + off[1])
                rr = math.hypot(*off)
                t1 = t0 + (-sweep if cw else sweep)
                end[a0] = round(c[0] + rr * math.cos(t1), 4) if sweep else pos[a0]
                end[a1] = round(c[1] + rr * math.sin(t1), 4) if sweep else pos[a1]
                centre_words = f"{'IJK'[a0]}{_num(off[0])}{'IJK'[a1]}{_num(off[1])}"
            else:                                                      # R: chord shorter than the diameter
                d = rad * rnd.uniform(0.05, 1.9)
                ang = rnd.uniform(0, 2 * math.pi)
                end[a0] = round(pos[a0] + d * math.cos(ang), 4)
                end[a1] = round(pos[a1] + d * math.sin(ang), 4)
                centre_words = f"R{_num(rad if rnd.random() < 0.5 else -rad)}"
            if rnd.random() < 0.3:                                     # helical
                end[al] = round(pos[al] + rnd.uniform(-5, 5) / u, 4)
            # Grbl wants an axis word of the plane on every arc (error 32), a full circle too
            need = rnd.choice([a0, a1])
            words = ""
            for i in range(3):
                if end[i] != pos[i] or i == need:
                    v = end[i] - pos[i] if incremental else end[i]
                    words += f"{names[i]}{_num(v)}"
            line = f"{'G2' if cw else 'G3'}{words}{centre_words}{feed_word()}"
        elif r < 0.56:
            line = rnd.choice(["G17", "G18", "G19"])
        elif r < 0.62:
            line = rnd.choice(["G90", "G91"])
        elif r < 0.66:
            # G93 -> G94: an F word on the same line is taken unconverted by Grbl 1.1h (gc_execute_line
            # skips the inch conversion when the last mode was G93) and converted by LinuxCNC; the
            # generator gives F on the next line, where both agree
            inverse = not inverse
            line = "G93" if inverse else "G94"
        elif r < 0.70:
            line = f"G92{target() or 'X0'}" if rnd.random() < 0.8 else "G92.1"
        elif r < 0.75:
            p = rnd.randint(1, 6)
            vals = "".join(f"{a}{_num(round(rnd.uniform(-100, 100) / u, 4))}" for a in "XYZ" if rnd.random() < 0.8)
            line = f"G10L{rnd.choice([2, 20])}P{p}{vals or 'X0'}"
        elif r < 0.79:
            line = rnd.choice(["G54", "G55", "G56", "G57", "G58", "G59"])
        elif r < 0.82:
            line = f"G43.1Z{_num(round(rnd.uniform(-20, 20) / u, 4))}" if rnd.random() < 0.7 else "G49"
        elif r < 0.85:
            if it.state.distance == "G91":
                continue
            vals = "".join(f"{a}{_num(round(rnd.uniform(-100, 0) / u, 4))}" for a in "XYZ" if rnd.random() < 0.7)
            g = rnd.choice(["G0", "G1"])
            if not vals or (g == "G1" and inverse):
                continue
            line = f"G53{g}{vals}"
        elif r < 0.89:
            line = rnd.choice(["G28", "G30", "G28.1", "G30.1"])
        elif r < 0.92:
            line = f"G4P{rnd.uniform(0, 1):.2f}"
        else:
            line = rnd.choice(["M3S1000", "M4S500", "M5", "M7", "M8", "M9", f"S{rnd.randint(0, 20000)}"])
        it.execute(clean_line(line), len(prog) + 1)
        prog.append(line)
        if line == "G94":
            prog.append(f"F{rnd.randint(50, 5000) / u:.2f}")
            it.execute(clean_line(prog[-1]), len(prog))
    return prog


SEEDS = list(range(40))


@pytest.mark.parametrize("seed", SEEDS)
def test_random_program_means_the_same_to_rs274(seed: int) -> None:
    prog = random_program(seed)
    assert compare(prog) >= 20


# ---------------------------------------------------------------- real programs
TABLE = TESTS / "cam" / "profiles" / "table_1200.toml"
#: every shared drawing, with the options that make it a program (units where the file has none, a
#: machine mode per file so that knife, laser, plasma and router posts are all read back)
DRAWINGS = {
    "ez_1_polylines.dxf": {"units": "mm", "place": "center", "mode": "knife"},
    "ez_3_us_main.dxf": {"place": "lower-left", "mode": "laser"},
    "ez_AC1003_LINE_Example.dxf": {"units": "mm", "place": "lower-left", "mode": "plasma", "cut_open": True},
    "ez_Leica_Disto_S910.dxf": {"units": "mm", "place": "lower-left", "mode": "router"},
    "ez_POLI-ALL210_12.DXF": {"units": "mm", "place": "lower-left", "mode": "knife", "tabs": 2},
    "ez_bin_dxf_r12.dxf": {"units": "mm", "place": "lower-left", "mode": "laser", "cut_open": True},
    "ez_cc_dxflib.dxf": {"units": "mm", "place": "lower-left", "mode": "plasma"},
    "ez_custom_blocks.dxf": {"place": "lower-left", "mode": "router", "tabs": 1},
    "ez_duplicate_handles.dxf": {"units": "mm", "place": "lower-left", "mode": "knife", "lead": "line"},
    "ez_forms.dxf": {"place": "lower-left", "mode": "laser"},
    "ez_hatches_2.dxf": {"units": "mm", "place": "lower-left", "mode": "plasma"},
    "ez_issue1106.dxf": {"units": "mm", "place": "lower-left", "mode": "router"},
    "ez_no_layouts.dxf": {"place": "lower-left", "mode": "knife"},
    "ez_recover01.dxf": None,       # no program: a self-intersecting contour (test_cam_real_files.py)
}


def test_every_shared_drawing_is_read_back_by_the_oracle() -> None:
    assert sorted(p.name for p in DXF.iterdir() if p.suffix.lower() == ".dxf") == sorted(DRAWINGS)


def _with_origin(prof, lines: list[str]) -> list[str]:
    """The profile's G54 set by the program itself, so both interpreters start from the same offsets
    (after a leading ``%``, which LinuxCNC wants on the first line)."""
    x, y, z = prof.work_origin
    head = lines[:1] if lines[:1] == ["%"] else []
    return head + [f"G10L2P1X{_num(x)}Y{_num(y)}Z{_num(z)}"] + lines[len(head):]


@pytest.mark.parametrize("name", sorted(DRAWINGS))
def test_cam_output_of_every_shared_drawing_means_the_same_to_rs274(name: str) -> None:
    prof = load_profile(TABLE)
    opts = DRAWINGS[name]
    if opts is None:
        with pytest.raises(GeometryError):
            plan_job(str(DXF / name), prof, CamOptions(units="mm", cut_open=True))
        return
    res = plan_job(str(DXF / name), prof, CamOptions(**opts))
    prog = _with_origin(prof, res.gcode.splitlines())
    assert compare(prog) >= 4


@pytest.mark.parametrize("mode", ["knife", "laser", "plasma", "router"])
def test_linuxcnc_post_read_by_linuxcnc_moves_as_the_grbl_post_read_by_us(mode: str) -> None:
    """CAM's two posts mean the same motion: the LinuxCNC dialect through rs274, the Grbl one through ours."""
    prof = load_profile(TABLE)
    opts = {**DRAWINGS["ez_forms.dxf"], "mode": mode}
    grbl = _with_origin(prof, plan_job(str(DXF / "ez_forms.dxf"), prof, CamOptions(**opts)).gcode.splitlines())
    lcnc = _with_origin(prof, plan_job(str(DXF / "ez_forms.dxf"), prof,
                                       CamOptions(**opts, post="linuxcnc")).gcode.splitlines())
    assert any(ln.startswith("G64") or " G64" in ln for ln in lcnc)      # really the other dialect
    assert same_motions(grbl, our_moves(grbl), oracle_moves(lcnc)) > 400


def _literal(path: Path, name: str) -> object:
    """A module-level literal (``NAME = [...]`` or a string) of a test file, read without importing it."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{path}: no literal {name}")


#: the suite's own G-code programs (file, variable, WCS G54 the tests give it)
TEST_PROGRAMS = [
    ("grbl_driver/test_grbl_journal_resume.py", "PROG", None),
    ("grbl_driver/test_grbl_rfc2217.py", "PROGRAM", None),
    ("modbus/conftest.py", "PROGRAM", (-200.0, -200.0, -10.0)),
    ("modbus/test_mb_program.py", "PROGRAM", (-200.0, -200.0, -10.0)),
]


@pytest.mark.parametrize("path,name,g54", TEST_PROGRAMS, ids=[f"{p}:{n}" for p, n, _ in TEST_PROGRAMS])
def test_the_suites_programs_mean_the_same_to_rs274(path: str, name: str, g54) -> None:
    value = _literal(TESTS / path, name)
    lines = value.strip().splitlines() if isinstance(value, str) else list(value)
    if g54 is not None:
        lines = [f"G10L2P1X{_num(g54[0])}Y{_num(g54[1])}Z{_num(g54[2])}"] + lines
    assert compare(lines) >= 5


def test_the_oracle_notices_a_wrong_meaning() -> None:
    """The comparison is not vacuous: rs274's reading is checked by hand, and a different meaning fails."""
    good = ["G21G90G94", "G1X10Y0F500", "G2X20Y0I5J0", "G93G1X30F2"]
    assert compare(good) == 3
    theirs = oracle_moves(good)
    assert theirs[1].kind == "arc" and theirs[1].center[:2] == pytest.approx((15.0, 0.0), abs=1e-4)
    assert theirs[1].turn < 0 and theirs[2].feed == pytest.approx(20.0, abs=1e-6)  # 10 mm at 2/min
    for wrong in (["G21G90G94", "G1X10Y0F500", "G3X20Y0I5J0", "G93G1X30F2"],      # the other direction
                  ["G21G90G94", "G1X10Y0F500", "G2X20Y0I5J0", "G93G1X30.002F2"],   # 0.002 mm off
                  ["G21G90G94", "G1X10Y0F500", "G2X20Y0I5J0", "G93G1X30F2.001"]):   # another feed
        with pytest.raises(AssertionError):
            same_motions(good, our_moves(good), oracle_moves(wrong))
    with pytest.raises(AssertionError, match="rs274"):
        oracle_moves(["G21", "G2X10Y0R3F100"])      # no arc of radius 3 spans 10 mm: rs274 rejects it
