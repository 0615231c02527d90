"""The import structure the brief asks for, read from the source (every import, TYPE_CHECKING ones too):
drivers/ is the link layer and imports no machine backend, job, face or simulator; the machine layer's
modules sit in cellctl/machine and cellctl/job; and there are no import circles in simulators/grbl or in
the demo (issue 9)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN_IN_DRIVERS = ("cellctl.machine", "cellctl.job", "cellctl.commands", "cellctl.tui", "cellctl.cell",
                        "simulators")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str) -> bool:
    base = ROOT / name.replace(".", "/")
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imports(path: Path) -> set[str]:
    """Every module ``path`` imports (absolute names): ``from a import b`` is ``a.b`` when that is a
    module (a submodule of package ``a``), else ``a``."""
    tree = ast.parse(path.read_text(), str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if is_module(sub) else node.module)
    return out


def graph(package: str) -> dict[str, set[str]]:
    files = sorted((ROOT / package.replace(".", "/")).rglob("*.py"))
    names = {module_name(f): f for f in files}
    return {m: {i for i in imports(f) if i in names and i != m} for m, f in names.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in g:
        if v not in index:
            visit(v)
    return out


def test_drivers_are_links_only() -> None:
    bad = {module_name(f): sorted(i for i in imports(f) if i.startswith(FORBIDDEN_IN_DRIVERS))
           for f in (ROOT / "drivers").rglob("*.py")}
    assert {m: i for m, i in bad.items() if i} == {}


def test_every_machine_backend_and_the_runner_live_in_the_machine_layer() -> None:
    for rel in ("cellctl/machine/grbl.py", "cellctl/machine/modbus.py", "cellctl/machine/spindle_gate.py",
                "cellctl/machine/factory.py", "cellctl/job/runner.py"):
        assert (ROOT / rel).is_file(), rel
    assert not (ROOT / "drivers" / "modbus" / "machine.py").exists()
    assert not (ROOT / "drivers" / "modbus" / "job.py").exists()


def test_no_import_circles_in_the_grbl_simulator_or_the_demo() -> None:
    assert cycles(graph("simulators.grbl")) == []
    demo = {m: {d for d in deps if d.startswith("cellctl.demo")} for m, deps in graph("cellctl").items()
            if m.startswith("cellctl.demo")}
    assert cycles(demo) == []
    assert "cellctl.demo" not in imports(ROOT / "cellctl" / "demo_steps.py")


def test_cell_stages_never_import_a_simulator() -> None:
    """A stage runs the same on a real capture: what it knows of a simulated one it reads from the job
    folder (JOB/sim-truth.json), never from ``simulators``."""
    files = list((ROOT / "cellctl" / "cell" / "steps").rglob("*.py"))
    assert files
    bad = {module_name(f): sorted(i for i in imports(f) if i.startswith("simulators")) for f in files}
    assert {m: i for m, i in bad.items() if i} == {}
