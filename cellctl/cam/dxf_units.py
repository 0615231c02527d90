"""Where a drawing's unit comes from, said plainly; and paper-space layouts (their paper units and
viewport scale). Lengths: factors from the file's unit to mm."""

from __future__ import annotations

import ezdxf

from cellctl.errors import DxfError

#: unit names an operator may give with ``--units``, to ezdxf InsertUnits codes
UNIT_CODES: dict[str, int] = {
    "in": 1, "inch": 1, "ft": 2, "mi": 3, "mm": 4, "cm": 5, "m": 6, "km": 7, "uin": 8, "mil": 9,
    "yd": 10, "um": 13, "dm": 14,
}
_CODE_NAMES = {1: "in", 2: "ft", 3: "mi", 4: "mm", 5: "cm", 6: "m", 7: "km", 8: "uin", 9: "mil", 10: "yd",
               13: "um", 14: "dm"}
_LONG = {"in": "inches", "ft": "feet", "mi": "miles", "mm": "mm", "cm": "cm", "m": "metres", "km": "km",
         "uin": "microinches", "mil": "mils", "yd": "yards", "um": "micrometres", "dm": "dm"}


def drawing_units(doc: ezdxf.document.Drawing, path: str, override: str | None, default: str | None = None
                  ) -> tuple[str, str, float, str]:
    """(unit name, where it came from, factor to mm, one plain sentence of where it came from).

    Precedence: ``override`` (--units), a length unit in $INSUNITS, ``default`` (the shop's unit for
    unitless drawings, from the machine profile), $MEASUREMENT (0 inch, 1 mm); else DxfError.
    """
    def code_of(name: str, what: str) -> int:
        code = UNIT_CODES.get(name.lower())
        if code is None:
            raise DxfError(f"{path}: unknown unit '{name}' in {what} (use one of {', '.join(sorted(UNIT_CODES))})")
        return code

    def result(code: int, how: str, note: str) -> tuple[str, str, float, str]:
        name = _CODE_NAMES[code]
        return name, how, float(ezdxf.units.conversion_factor(code, 4)), f"units: {_LONG[name]}, from {note}"

    ins = doc.header.get("$INSUNITS", None)
    meas = doc.header.get("$MEASUREMENT", None)
    told = f"$INSUNITS = {int(ins)}" if ins is not None else "no $INSUNITS"
    told += f", $MEASUREMENT = {int(meas)}" if meas is not None else ", no $MEASUREMENT"
    if override:
        return result(code_of(override, "--units"), "--units", f"--units (the drawing says {told})")
    if ins is not None and int(ins) != 0:
        if int(ins) not in _CODE_NAMES:
            raise DxfError(f"{path}: $INSUNITS={ins} is not a length unit this stage supports; pass --units")
        return result(int(ins), "$INSUNITS", f"$INSUNITS = {int(ins)}")
    if default:
        return result(code_of(default, "the profile's work.default_units"), "profile",
                      f"the machine profile's work.default_units ({told})")
    if meas is not None:
        code = 4 if int(meas) == 1 else 1
        return result(code, "$MEASUREMENT", f"$MEASUREMENT = {int(meas)}; "
                      + ("$INSUNITS = 0 (unitless)" if ins is not None else "no $INSUNITS"))
    raise DxfError(f"{path}: drawing has no units ($INSUNITS unset or unitless, no $MEASUREMENT); "
                   f"pass --units mm|in|cm|m|ft (or set [work] default_units in the machine profile)")


def layout_named(doc: ezdxf.document.Drawing, name: str, path: str):  # type: ignore[no-untyped-def]
    """The paper-space layout called ``name`` (case-insensitive); None for model space."""
    names = doc.layouts.names_in_taborder()
    for n in names:
        if n.lower() == name.lower():
            return None if n.lower() == "model" else doc.layouts.get(n)
    raise DxfError(f"{path}: no layout named '{name}' (layouts: {', '.join(names)})")


def space_units(doc: ezdxf.document.Drawing, space, path: str, override: str | None,  # type: ignore[no-untyped-def]
                default: str | None) -> tuple[str, str, float, str]:
    """Units of model space (header), or of a layout: its paper units (mm or inches) times 1/viewport scale."""
    if space.is_modelspace:
        return drawing_units(doc, path, override, default)
    dl = space.dxf_layout.dxf
    if override:
        name, how, scale, note = drawing_units(doc, path, override)
    else:
        inch = int(dl.get("plot_paper_units", 1)) == 0
        name, how = ("in", "layout") if inch else ("mm", "layout")
        scale = 25.4 if inch else 1.0
        note = f"units: {_LONG[name]}, from the paper units of layout '{space.name}'"
    views = [v for v in space.viewports() if v.dxf.get("id", 2) != 1 and v.dxf.get("view_height", 0) > 0]
    if len(views) == 1:
        vs = float(views[0].dxf.height) / float(views[0].dxf.view_height)  # paper per model
        if vs > 0 and abs(vs - 1.0) > 1e-9:
            scale /= vs
            note += f"; viewport scale 1:{1 / vs:g}, so the drawing is cut {1 / vs:g} times its paper size"
    return name, how, scale, note



__all__ = ["UNIT_CODES", "drawing_units", "layout_named", "space_units"]
