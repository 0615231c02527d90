"""Cuts to G-code text for GRBL (default) or LinuxCNC, in knife, laser, plasma or router mode.

Work coordinates in mm (G21 G90 G54), feeds mm/min, dwell s. Arcs are G2/G3 with
incremental I/J centres. Every endpoint and every arc's extent is checked against
the machine's work envelope before a line is kept: a job that would leave it
refuses to build (:class:`EnvelopeError`). Comments carry only characters no
controller can take for a command or a real-time byte.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from cellctl.cam import POSTS
from cellctl.cam.segments import Segments, Source, arc_geometry, bounds, lengths
from cellctl.cam.toolpath import Cut, split_at_lengths
from cellctl.errors import ConfigError, EnvelopeError
from cellctl.profile import Envelope, MachineProfile

_UNSAFE = re.compile(r"[^A-Za-z0-9 _.,:/=+#*-]+")


def sanitize_comment(text: str, limit: int = 60) -> str:
    """A ``( ... )`` comment with only safe characters (no parentheses, ``;``, ``%``, ``$``, ``?!~``, non-ASCII)."""
    clean = _UNSAFE.sub(" ", text)
    clean = " ".join(clean.split())[:limit].strip()
    return f"({clean})" if clean else ""


def _num(v: float) -> str:
    """A coordinate at 0.1 um resolution (mm), shortest form: ``12.5``, ``-3``, ``0.0001``."""
    r = round(v, 4)
    if r == int(r):
        return str(int(r))
    return repr(r)


def _nums(values: np.ndarray) -> list[str]:
    """:func:`_num` of a whole array (the hot loop of G-code output)."""
    r = np.round(values, 4)
    ints = r == np.trunc(r)
    return [str(int(x)) if i else repr(x) for x, i in zip(r.tolist(), ints.tolist())]


@dataclass
class Piece:
    """A run of moves for previews and statistics: kind rapid|cut|lead|tab, XY segments at one Z (mm)."""

    kind: str
    seg: Segments
    z: float
    order: int


@dataclass
class Program:
    lines: list[str]
    pieces: list[Piece] = field(default_factory=list)
    pierces: int = 0

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


@dataclass(frozen=True)
class CutSettings:
    """What the post needs besides the cuts. Lengths mm, feeds mm/min, times s."""

    mode: str
    feed: float
    plunge_feed: float
    cut_z: float
    pass_depth: float
    safe_z: float
    power: float
    pierce_delay: float
    tab_height: float = 0.5


_PENDING = "\0path"  # placeholder line for a path formatted in Emitter.finish


class Emitter:
    """Writes G-code lines and records pieces, checking every target against the envelope."""

    def __init__(self, post: str, envelope: Envelope, sources: list[Source], where: str) -> None:
        if post not in POSTS:
            raise ConfigError(f"unknown post-processor '{post}' (use {', '.join(POSTS)})")
        self.post = post
        self.env = envelope
        self.sources = sources
        self.where = where
        self.lines: list[str] = []
        self.pieces: list[Piece] = []
        self.pos = [0.0, 0.0, 0.0]
        self.feed = -1.0
        self.order = 0
        self.pierces = 0
        self.xy_checked = False  # set when every path was checked at once (see emit_program)
        self._pending: list[tuple[Segments, str]] = []

    # -- checks -------------------------------------------------------------------------------------------
    def _refuse(self, point: tuple[float, float, float], src: int | None, what: str) -> None:
        bad = self.env.violations(point)
        ent = f" ({self.sources[src].describe()})" if src is not None and 0 <= src < len(self.sources) else ""
        raise EnvelopeError(f"{self.where}: {what} at ({point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f}) mm{ent} "
                            f"leaves the machine envelope: {', '.join(bad)}")

    def check_path(self, seg: Segments, z: float, what: str) -> None:
        if len(seg) == 0:
            return
        if self.xy_checked:
            self._check((float(seg.start[0, 0]), float(seg.start[0, 1]), z), int(seg.src[0]), what)
            return
        x0, y0, x1, y1 = bounds(seg)
        (ex0, ex1), (ey0, ey1), (ez0, ez1) = self.env.limits()
        tol = 1e-6
        if x0 >= ex0 - tol and x1 <= ex1 + tol and y0 >= ey0 - tol and y1 <= ey1 + tol and ez0 - tol <= z <= ez1 + tol:
            return
        for k in range(len(seg)):
            one = seg.take(np.array([k]))
            a, b, c, d = bounds(one)
            for p in ((a, b, z), (c, d, z), (a, d, z), (c, b, z)):
                if not self.env.contains(p):
                    self._refuse(p, int(seg.src[k]), what)

    # -- moves --------------------------------------------------------------------------------------------
    def raw(self, line: str) -> None:
        self.lines.append(line)

    def rapid_z(self, z: float) -> None:
        self._check((self.pos[0], self.pos[1], z), None, "rapid")
        self.lines.append(f"G0 Z{_num(z)}")
        self.pos[2] = z

    def rapid_xy(self, x: float, y: float, src: int | None) -> None:
        self._check((x, y, self.pos[2]), src, "rapid")
        seg = Segments(np.array([self.pos[:2]]), np.array([[x, y]]), np.zeros(1), np.zeros(1, dtype=np.int64))
        self.pieces.append(Piece("rapid", seg, self.pos[2], self.order))
        self.lines.append(f"G0 X{_num(x)} Y{_num(y)}")
        self.pos[0], self.pos[1] = x, y

    def plunge(self, z: float, feed: float) -> None:
        self._check((self.pos[0], self.pos[1], z), None, "plunge")
        self.lines.append(f"G1 Z{_num(z)} F{_num(feed)}")
        self.feed = feed
        self.pos[2] = z

    def _check(self, p: tuple[float, float, float], src: int | None, what: str) -> None:
        if not self.env.contains(p):
            self._refuse(p, src, what)

    def path(self, seg: Segments, feed: float, kind: str) -> None:
        """G1/G2/G3 moves along ``seg`` at the current Z; formatted later, all at once (see :meth:`finish`)."""
        if len(seg) == 0:
            return
        self.check_path(seg, self.pos[2], kind)
        self._pending.append((seg, f" F{_num(feed)}" if feed != self.feed else ""))
        self.lines.append(_PENDING)
        self.feed = feed
        self.pieces.append(Piece(kind, seg, self.pos[2], self.order))
        self.pos[0], self.pos[1] = float(seg.end[-1, 0]), float(seg.end[-1, 1])

    def finish(self) -> list[str]:
        """The program lines, every pending path formatted in one vectorised pass."""
        if not self._pending:
            return [ln for ln in self.lines if ln]
        allseg = Segments.concat([p[0] for p in self._pending])
        c, _ = arc_geometry(allseg.start, allseg.end, allseg.bulge)
        # an arc whose sagitta is below the output resolution is a straight line (and a huge I/J)
        sagitta = np.abs(allseg.bulge) * 0.5 * np.hypot(*(allseg.end - allseg.start).T)
        arc = (sagitta > 2e-4).tolist()
        ij = c - allseg.start
        xs, ys = _nums(allseg.end[:, 0]), _nums(allseg.end[:, 1])
        ii, jj = _nums(ij[:, 0]), _nums(ij[:, 1])
        g = ["G3" if b > 0 else "G2" for b in allseg.bulge.tolist()]
        body = [f"{g[k]} X{xs[k]} Y{ys[k]} I{ii[k]} J{jj[k]}" if a else f"G1 X{xs[k]} Y{ys[k]}"
                for k, a in enumerate(arc)]
        out: list[str] = []
        k = 0
        pend = iter(self._pending)
        for ln in self.lines:
            if ln is _PENDING:
                seg, fword = next(pend)
                n = len(seg)
                chunk = body[k:k + n]
                if fword:
                    chunk[0] += fword
                out.extend(chunk)
                k += n
            elif ln:
                out.append(ln)
        return out

    def dwell(self, seconds: float) -> None:
        if seconds > 0:
            self.lines.append(f"G4 P{_num(seconds)}")


def _tool_on(em: Emitter, st: CutSettings, z: float) -> None:
    em.pierces += 1
    if st.mode == "laser":
        em.raw(f"M4 S{_num(st.power)}")
        em.dwell(st.pierce_delay)
    elif st.mode == "plasma":
        em.rapid_z(st.cut_z)
        em.raw("M3")
        em.dwell(st.pierce_delay)
    else:  # knife, router: plunge into the material
        em.plunge(z, st.plunge_feed)
        em.dwell(st.pierce_delay)


def _tool_off(em: Emitter, st: CutSettings) -> None:
    if st.mode in ("laser", "plasma"):
        em.raw("M5")
    if st.mode != "laser":
        em.rapid_z(st.safe_z)


def _levels(st: CutSettings) -> list[float]:
    if st.mode != "router" or st.pass_depth <= 0 or st.cut_z >= 0:
        return [st.cut_z]
    n = int(np.ceil(-st.cut_z / st.pass_depth - 1e-9))
    return [max(st.cut_z, -st.pass_depth * (k + 1)) for k in range(n)]


def _cut_pieces(em: Emitter, cut: Cut, st: CutSettings, z: float) -> None:
    """The contour itself at depth z, with tabs: tool up/off over each tab (router: up to the tab top)."""
    if not cut.tabs:
        em.path(cut.path, st.feed, "cut")
        return
    marks = [m for ab in cut.tabs for m in ab]
    pieces = split_at_lengths(cut.path, marks)
    tab_top = st.cut_z + st.tab_height
    for k, piece in enumerate(pieces):
        is_tab = k % 2 == 1
        if not is_tab:
            em.path(piece, st.feed, "cut")
            continue
        if st.mode == "router":
            if z >= tab_top:
                em.path(piece, st.feed, "cut")
                continue
            em.plunge(tab_top, st.plunge_feed)
            em.path(piece, st.feed, "tab")
            em.plunge(z, st.plunge_feed)
        else:
            _tool_off(em, st)
            end = piece.end[-1]
            tab = Segments(np.array([em.pos[:2]]), np.array([end]), np.zeros(1), piece.src[:1].copy())
            em.rapid_xy(float(end[0]), float(end[1]), int(piece.src[0]))
            em.pieces[-1] = Piece("tab", tab, em.pos[2], em.order)
            if st.mode == "laser":
                em.raw(f"M4 S{_num(st.power)}")
            else:
                _tool_on(em, st, z)


def emit_program(cuts: list[Cut], points: list[tuple[float, float, int]], prof: MachineProfile,
                 st: CutSettings, post: str, sources: list[Source], where: str, title: str) -> Program:
    """The whole job as G-code lines (work coordinates, mm)."""
    em = Emitter(post, prof.work_envelope(), sources, where)
    if post == "linuxcnc":
        em.raw("%")
    em.raw(sanitize_comment(f"cellctl cam {title}"))
    em.raw(sanitize_comment(f"machine {prof.name}"))
    em.raw(sanitize_comment(f"mode {st.mode} post {post} units mm"))
    em.raw("G21 G90 G17 G94 G54" + (" G40 G49 G64 P0.01" if post == "linuxcnc" else ""))
    em.rapid_z(st.safe_z if st.mode != "laser" else st.cut_z)
    if st.mode == "router":
        em.raw(f"M3 S{_num(st.power)}")
    everything = Segments.concat([s for c in cuts for s in (c.lead_in, c.path, c.lead_out)])
    if len(everything):
        x0, y0, x1, y1 = bounds(everything)
        env = em.env
        em.xy_checked = env.contains((x0, y0, em.pos[2])) and env.contains((x1, y1, em.pos[2]))
    for x, y, src in points:  # pierce / drill marks first
        em.order += 1
        em.rapid_xy(x, y, src)
        _tool_on(em, st, _levels(st)[-1])
        _tool_off(em, st)
    for cut in cuts:
        em.order += 1
        levels = _levels(st)
        for z in levels:
            first = cut.lead_in.start[0] if len(cut.lead_in) else cut.path.start[0]
            em.rapid_xy(float(first[0]), float(first[1]), int(cut.path.src[0]))
            _tool_on(em, st, z)
            em.path(cut.lead_in, st.feed, "lead")
            _cut_pieces(em, cut, st, z)
            em.path(cut.lead_out, st.feed, "lead")
            _tool_off(em, st)
    if st.mode == "router":
        em.raw("M5")
    if st.mode == "laser":
        em.raw("M5")
        em.rapid_z(max(st.safe_z, st.cut_z))
    em.raw("M2")
    if post == "linuxcnc":
        em.raw("%")
    return Program(em.finish(), em.pieces, em.pierces)


def program_stats(prog: Program) -> dict[str, float]:
    """Cut, lead, tab and travel lengths (mm) from the recorded pieces."""
    key = {"cut": "cut_length_mm", "lead": "lead_length_mm", "tab": "tab_length_mm", "rapid": "travel_length_mm"}
    out = {}
    for kind, name in key.items():
        segs = Segments.concat([p.seg for p in prog.pieces if p.kind == kind])
        out[name] = float(lengths(segs).sum()) if len(segs) else 0.0
    return out


__all__ = ["POSTS", "Program", "Piece", "CutSettings", "emit_program", "program_stats", "sanitize_comment"]
