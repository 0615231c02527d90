"""Robustness: any sequence of words either executes or raises GcodeError with a Grbl code."""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st

from cellctl.errors import GcodeError
from cellctl.gcode import GRBL_ERRORS, Interpreter, arc_length, arc_points

G_CODES = [0, 1, 2, 3, 4, 10, 17, 18, 19, 20, 21, 28, 28.1, 30, 30.1, 38.2, 40, 43.1, 49, 53, 54, 55, 59,
           61, 80, 90, 91, 91.1, 92, 92.1, 93, 94, 1.5, 999]
M_CODES = [0, 1, 2, 3, 4, 5, 7, 8, 9, 30, 6, 3.5]
word = st.one_of(
    st.tuples(st.just("G"), st.sampled_from(G_CODES)),
    st.tuples(st.just("M"), st.sampled_from(M_CODES)),
    st.tuples(st.sampled_from("XYZIJKR"), st.sampled_from([0, 0.5, -3, 10, 25.4, -0.001])),
    st.tuples(st.sampled_from("FSPLTN"), st.sampled_from([0, 1, 2, 20, 300, 7.5, 256, -1])),
)


@settings(max_examples=400, deadline=None)
@given(st.lists(st.lists(word, max_size=6), min_size=1, max_size=8))
def test_random_lines_execute_or_raise_grbl_errors(lines) -> None:  # type: ignore[no-untyped-def]
    it = Interpreter(wcs={"G55": (-10.0, -20.0, 0.0)})
    for n, words in enumerate(lines, 1):
        text = "".join(f"{letter}{value}" for letter, value in words)
        before = (it.state, it.position, dict(it.wcs), it.g92, it.g28, it.g30, it.tlo)
        try:
            blocks = it.execute(text, n)
        except GcodeError as err:
            assert err.code in GRBL_ERRORS and err.line == n
            assert (it.state, it.position, dict(it.wcs), it.g92, it.g28, it.g30, it.tlo) == before
            continue
        for b in blocks:
            assert all(math.isfinite(v) for v in b.start + b.end + b.wco)
            assert math.isfinite(b.feed) and b.feed >= 0
            if b.center is not None:
                assert all(math.isfinite(v) for v in b.center)
                pts = arc_points(b, 0.01)
                assert pts[-1] == b.end and all(math.isfinite(v) for p in pts for v in p)
                assert math.isfinite(arc_length(b))
        if blocks and blocks[-1].kind not in ("pause", "end", "dwell"):
            assert blocks[-1].end == it.position
