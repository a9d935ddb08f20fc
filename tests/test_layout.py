"""The package's folders are the stages of the data flow; imports go one way, modules stay small.

campaign file -> run specs -> bench (transport -> protocol -> device) -> run files -> analysis
-> report (README "Layout"). Checked statically from the source (every import
statement, also those inside functions), so a new upward import or cycle fails here.
"""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "benchctl"

#: stage -> the stages it may import (besides itself). ``errors`` is the bottom.
ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "bench": {"errors"},
    "campaign": {"bench", "errors"},
    "acquire": {"campaign", "bench", "errors"},
    "analysis": {"bench"},
    "sim": {"bench", "errors"},
    "report": {"analysis", "acquire", "campaign", "bench", "errors"},
    "commands": {"report", "acquire", "campaign", "bench", "analysis", "errors"},
    "cli": {"commands", "errors"},
    "__main__": {"cli"},
    # the Python API (docs/api.md): after report/ in the flow; only the package root's lazy
    # names import it
    "api": {"report", "analysis", "acquire", "campaign", "bench", "errors"},
    "__init__": {"api"},
}
MAX_LINES = 400


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(path: Path, modules: dict[str, Path]) -> set[str]:
    """benchctl modules imported anywhere in ``path`` (a from-import of a submodule counts as
    that submodule)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("benchctl"))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if not node.module.startswith("benchctl"):
                continue
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                found.add(sub if sub in modules else node.module)
    return {m for m in found if m in modules}


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_module_belongs_to_a_known_stage() -> None:
    stages = {_stage(m) for m in _modules()}
    assert stages <= set(ALLOWED), sorted(stages - set(ALLOWED))


def test_imports_go_one_way() -> None:
    mods = _modules()
    bad = []
    for name, path in mods.items():
        here = _stage(name)
        for dep in _imports(path, mods):
            there = _stage(dep)
            if dep == "benchctl":
                continue  # the root package holds only the version
            if there != here and there not in ALLOWED[here]:
                bad.append(f"{name} -> {dep}")
    assert not bad, "imports against the flow: " + ", ".join(sorted(bad))


def test_only_the_package_root_imports_the_api() -> None:
    mods = _modules()
    users = sorted(n for n, p in mods.items() if _stage(n) not in ("api", "__init__")
                   and any(_stage(d) == "api" for d in _imports(p, mods)))
    assert users == []
    assert "benchctl.api" in _imports(mods["benchctl"], mods)  # the scan sees the lazy import


def test_nothing_outside_sim_imports_the_simulator() -> None:
    mods = _modules()
    users = [n for n, p in mods.items() if _stage(n) != "sim"
             and any(_stage(d) == "sim" for d in _imports(p, mods))]
    assert users == []


def test_no_import_cycle() -> None:
    mods = _modules()
    graph = {n: _imports(p, mods) - {n} for n, p in mods.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert cycles == []


def test_cycle_detector_finds_a_cycle(tmp_path: Path) -> None:
    """The import scan sees function-level imports (the old report cycle was one)."""
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from benchctl.report.compute.batch import analyse_file\n")
    assert _imports(src, _modules()) == {"benchctl.report.compute.batch"}


def test_modules_stay_small() -> None:
    big = {n: len(p.read_text(encoding="utf-8").splitlines()) for n, p in _modules().items()}
    over = {n: k for n, k in big.items() if k > MAX_LINES}
    assert not over, f"modules over {MAX_LINES} lines: {over}"


def test_docs_name_existing_modules_and_objects() -> None:
    """Every ``benchctl.x.y`` and ``benchctl/x/y.py`` named in README.md and docs/ exists."""
    import importlib
    import re

    root = PKG.parent
    texts = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    missing = []
    for doc in texts:
        text = doc.read_text(encoding="utf-8")
        for path in set(re.findall(r"\bbenchctl/[\w/]+\.py\b", text)):
            if not (root / path).is_file():
                missing.append(f"{doc.name}: {path}")
        for dotted in set(re.findall(r"\bbenchctl(?:\.[A-Za-z_]\w*)+", text)):
            parts = dotted.split(".")
            for k in range(len(parts), 0, -1):
                try:
                    obj = importlib.import_module(".".join(parts[:k]))
                except ImportError:
                    continue
                try:
                    for attr in parts[k:]:
                        obj = getattr(obj, attr)
                except AttributeError:
                    missing.append(f"{doc.name}: {dotted}")
                break
            else:
                missing.append(f"{doc.name}: {dotted}")
    assert not missing, missing


# --------------------------------------------------------------------------- rooms inside stages

#: analysis/ rooms (a sub-package, or a module at the stage's top) -> the rooms it may import.
#: Shared by all: ``_base`` (result types, sample sources) and ``_lazy`` (package re-exports).
ANALYSIS_ROOMS: dict[str, set[str]] = {
    "_base": set(),
    "_lazy": set(),
    "spectrum": set(),
    "allan": set(),
    "fit": {"allan"},
    "filters": {"allan"},
    "settings": {"filters"},
    "beat": {"settings"},
    "rate": {"beat"},
    "comb": {"spectrum", "beat", "rate", "settings"},
    "calibration": {"rate"},
    "filtered": {"filters", "settings", "fit"},
    "mismatch": {"allan", "fit"},
    "pipeline": {"spectrum", "allan", "fit", "filters", "settings", "beat", "rate", "comb",
                 "filtered", "mismatch"},
    "__init__": {"pipeline", "settings", "spectrum", "allan", "fit", "beat", "rate", "comb"},
}
#: report/ rooms -> the rooms it may import. Renderers never compute; computing never renders.
REPORT_ROOMS: dict[str, set[str]] = {
    "model": set(),
    "metrics": set(),
    "files": set(),
    "reduce": set(),
    "progress": set(),
    "tables": {"model", "metrics"},
    "compute": {"model", "metrics", "tables", "files", "reduce"},
    "render": {"model", "metrics", "tables", "files", "reduce"},
    "tools": {"compute", "render", "model", "metrics", "tables", "files"},
    "service": {"compute", "render", "tools", "model", "metrics", "tables", "files"},
    "__init__": set(),
}
ROOMS = {"analysis": (ANALYSIS_ROOMS, {"_base", "_lazy"}), "report": (REPORT_ROOMS, set())}
MAX_MODULES_PER_FOLDER = 15


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[2] if len(parts) > 2 else "__init__"


def test_every_module_belongs_to_a_known_room() -> None:
    unknown = [n for n in _modules() if _stage(n) in ROOMS
               and _room(n) not in ROOMS[_stage(n)][0]]
    assert unknown == []


def _room_violations(mods: dict[str, Path], scanned: dict[str, Path]) -> list[str]:
    """Imports of ``scanned`` modules that go against their stage's room rules."""
    bad = []
    for name, path in scanned.items():
        stage = _stage(name)
        if stage not in ROOMS:
            continue
        rules, shared = ROOMS[stage]
        here = _room(name)
        for dep in _imports(path, mods):
            if _stage(dep) != stage or dep == f"benchctl.{stage}":
                continue
            there = _room(dep)
            if there != here and there not in rules[here] | shared:
                bad.append(f"{name} -> {dep}")
    return sorted(bad)


def test_rooms_inside_a_stage_import_one_way() -> None:
    """E.g. ``fit/`` may use ``allan/``, never the reverse; renderers never compute."""
    mods = _modules()
    bad = _room_violations(mods, mods)
    assert not bad, "imports against the rooms' order: " + ", ".join(bad)


def test_room_rules_catch_a_renderer_that_computes(tmp_path: Path) -> None:
    src = tmp_path / "m.py"
    src.write_text("from benchctl.report.compute import batch\n"
                   "from benchctl.analysis.fit.model import TERMS\n")
    fake = {"benchctl.report.render.fake": src, "benchctl.analysis.allan.fake": src}
    assert _room_violations(_modules(), fake) == [
        "benchctl.analysis.allan.fake -> benchctl.analysis.fit.model",
        "benchctl.report.render.fake -> benchctl.report.compute.batch"]


def test_no_folder_holds_more_than_15_modules() -> None:
    crowded = {}
    for folder in [PKG, *(p for p in PKG.rglob("*") if p.is_dir() and p.name != "__pycache__")]:
        plain = [p for p in folder.glob("*.py") if p.name != "__init__.py"]
        if len(plain) > MAX_MODULES_PER_FOLDER:
            crowded[str(folder.relative_to(PKG.parent))] = len(plain)
    assert not crowded, crowded


def test_documented_public_api_is_importable() -> None:
    """The names README and docs promise: the package re-exports them from the rooms."""
    from benchctl.analysis import allan, analyze_run, analyze_samples  # noqa: F401
    from benchctl.analysis.allan import AllanResult, tau_grid
    from benchctl.analysis.allan import allan as allan_fn

    assert callable(allan_fn) and callable(analyze_run) and callable(analyze_samples)
    assert AllanResult.__name__ == "AllanResult" and callable(tau_grid)


def test_docs_name_only_relative_paths() -> None:
    """README and docs name files relative to the repository (no path of one machine)."""
    import re

    root = PKG.parent
    absolute = re.compile(r"(?<![\w.~])/(?:work|home|root|Users|mnt|opt/agents)/[\w./-]+")
    found = [f"{doc.relative_to(root)}: {m}" for doc in [root / "README.md",
                                                          *sorted((root / "docs").rglob("*.md"))]
             for m in absolute.findall(doc.read_text(encoding="utf-8"))]
    assert found == []


def test_every_doc_page_is_linked_from_the_index() -> None:
    root = PKG.parent
    index = (root / "docs" / "analysis.md").read_text(encoding="utf-8")
    pages = sorted(p.name for p in (root / "docs" / "analysis").glob("*.md"))
    assert pages and all(f"(analysis/{p})" in index for p in pages)
