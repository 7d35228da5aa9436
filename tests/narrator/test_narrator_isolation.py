"""The narrator is off the actuation path by construction: checked on the source itself.

1. Nothing in ``igate.narrator`` imports ``igate.control`` or ``igate.drone``, directly
   or through any other ``igate`` module it imports (the import graph is walked with
   ``ast``, so imports inside functions count too).
2. No module of ``igate.control`` imports ``igate.narrator``: control cannot read what
   the narrator writes.  (Control is being written concurrently: the check holds for
   whatever is there, including an empty package.)
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import igate

SRC = Path(igate.__file__).resolve().parent  # src/igate
FORBIDDEN = ("igate.control", "igate.drone")


def _module_file(name: str) -> Path | None:
    rel = Path(*name.split(".")[1:]) if name != "igate" else Path()
    for cand in (SRC / rel / "__init__.py", (SRC / rel).with_suffix(".py")):
        if cand.is_file():
            return cand
    return None


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC).with_suffix("")
    parts = ["igate", *rel.parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _igate_imports(path: Path) -> set[str]:
    """Every igate module named by an import in ``path`` (absolute or relative)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # "from igate.x import y" may import the submodule igate.x.y
            names = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        out.update(n for n in names if n == "igate" or n.startswith("igate."))
    return out


def _closure(start: list[Path]) -> dict[str, list[str]]:
    """module -> import chain from the start set, for every igate module reachable."""
    chains: dict[str, list[str]] = {}
    todo = [(_module_name(p), [_module_name(p)]) for p in start]
    while todo:
        name, chain = todo.pop()
        if name in chains:
            continue
        chains[name] = chain
        f = _module_file(name)
        if f is None:
            continue  # "from igate.x import y" where y is not a module
        for dep in _igate_imports(f):
            if _module_file(dep) is not None or any(dep.startswith(x) for x in FORBIDDEN):
                todo.append((dep, chain + [dep]))
    return chains


def test_narrator_never_imports_control_or_drone():
    files = sorted((SRC / "narrator").rglob("*.py"))
    assert len(files) >= 8  # the scan really covers the package
    chains = _closure(files)
    assert "igate.narrator.worker" in chains and "igate.clock" in chains
    bad = {m: c for m, c in chains.items() if any(m == x or m.startswith(x + ".") for x in FORBIDDEN)}
    assert bad == {}, f"narrator reaches actuation code: {bad}"


def test_the_scanner_sees_forbidden_imports(tmp_path, monkeypatch):
    """Guard the guard: a planted import is found (directly and through a relative import)."""
    fake = tmp_path / "igate"
    (fake / "narrator").mkdir(parents=True)
    (fake / "control").mkdir()
    (fake / "__init__.py").write_text("")
    (fake / "control" / "__init__.py").write_text("")
    (fake / "narrator" / "__init__.py").write_text("from . import helper\n")
    (fake / "narrator" / "helper.py").write_text("def f():\n    from ..control import arbiter\n")
    monkeypatch.setattr(sys.modules[__name__], "SRC", fake)
    chains = _closure(sorted((fake / "narrator").rglob("*.py")))
    assert any(m.startswith("igate.control") for m in chains)


def test_control_never_imports_the_narrator():
    control = SRC / "control"
    files = sorted(control.rglob("*.py")) if control.is_dir() else []
    readers = {}
    for f in files:
        hits = sorted(m for m in _igate_imports(f) if m == "igate.narrator" or m.startswith("igate.narrator."))
        # A string lookup (importlib.import_module("igate.narrator")) would dodge ast: grep too.
        if hits or "igate.narrator" in f.read_text(encoding="utf-8"):
            readers[str(f.relative_to(SRC))] = hits or ["(mentioned by name)"]
    assert readers == {}, f"control reads narrator output: {readers}"


# ---------------------------------------------------------------- the rest of the import graph (issue 15)


def _reach(package: str) -> dict[str, list[str]]:
    files = sorted((SRC / package).rglob("*.py"))
    assert files, f"igate.{package} has no modules"
    return _closure(files)


def _bad(chains: dict[str, list[str]], forbidden: tuple[str, ...]) -> dict[str, list[str]]:
    return {m: c for m, c in chains.items() if any(m == x or m.startswith(x + ".") for x in forbidden)}


def test_runtime_never_imports_the_demo_or_the_emulator():
    """The CLI and the demo inject the emulator and its scene; the runtime reaches neither
    (transitively: through any igate module it imports)."""
    chains = _reach("runtime")
    assert "igate.runtime.step" in chains and "igate.drone.link" in chains
    assert _bad(chains, ("igate.demo", "igate.emulator")) == {}


def test_perception_never_imports_control():
    assert _bad(_reach("perception"), ("igate.control",)) == {}


def test_the_wire_protocol_never_imports_sockets():
    tree = ast.parse((SRC / "drone" / "protocol.py").read_text(encoding="utf-8"))
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not names & {"socket", "socketserver", "asyncio"}
    assert _bad(_closure([SRC / "drone" / "protocol.py"]), ("igate.drone.link", "igate.drone.state",
                                                           "igate.drone.video", "igate.drone.rc")) == {}


def test_src_never_imports_tests():
    hits = {}
    for f in sorted(SRC.rglob("*.py")):
        tree = ast.parse(f.read_text(encoding="utf-8"))
        for n in ast.walk(tree):
            mods = [a.name for a in n.names] if isinstance(n, ast.Import) else (
                [n.module or ""] if isinstance(n, ast.ImportFrom) and not n.level else [])
            bad = [m for m in mods if m == "tests" or m.startswith("tests.") or m in ("conftest", "shared_testdata")]
            if bad:
                hits[str(f.relative_to(SRC))] = bad
    assert hits == {}


def test_the_frame_contract_and_vocabulary_are_neutral():
    """igate.frames (the frame contract) depends on no role package."""
    chains = _closure([SRC / "frames.py"])
    assert _bad(chains, ("igate.drone", "igate.camera", "igate.perception", "igate.runtime", "igate.control")) == {}


def test_identity_never_imports_analysis_or_runlog():
    """The live identity gate is not the offline evaluation (igate.analysis.faces) and writes
    no run records (issue 15: identity -> analysis and identity -> runlog gone)."""
    chains = _reach("identity")
    assert "igate.identity.gate" in chains
    assert _bad(chains, ("igate.analysis", "igate.runlog")) == {}


def test_the_run_record_reader_needs_no_control():
    """Reading a run directory (runlog) names modes from the vocabulary, not the arbiter."""
    assert _bad(_reach("runlog"), ("igate.control", "igate.runtime", "igate.drone")) == {}
