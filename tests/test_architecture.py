"""The house rules, checked on the source: which package may import what, no private names
across modules, no cycles between packages nor between the files of one package, small
modules, light flight processes, and ``sim`` physics only.

Layering (docs/design.md): cli -> demo -> rl -> evaluate -> autopilot -> process -> sim;
the model packages (rlpilot/models/<name>/) above the engines: they import the engines, no
engine imports them; the registry (rlpilot/models/__init__.py, ``registry`` here) at the
bottom, which every package may use to reach a model by name;
sitl (the simulator process) beside autopilot: sitl -> process -> sim, the two never import
each other; trim_cli (``rlpilot trim``) -> sim; link, viz, errors and tables at the bottom.
Every import counts, also the lazy ones inside functions; only imports under
``if TYPE_CHECKING:`` (annotations, never run) do not count for the file-level circles.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "rlpilot"
MAX_LINES = 400

#: What each rlpilot package may import from the others (the root package ``rlpilot`` and
#: ``__main__`` are the top, with cli). Anything not listed is an upward or sideways arrow.
BOTTOM = {"errors", "tables", "registry"}  # shared exceptions, the table renderer, the model registry
ENGINES = {"link", "viz", "sim", "process", "sitl", "autopilot", "trim_cli", "evaluate", "rl"}
ALLOWED = {
    "errors": set(),
    "registry": set(),  # rlpilot/models/__init__.py: imports the model packages by name only
    "models": BOTTOM | ENGINES,  # a model's layers: its pieces of each engine
    "tables": set(),
    "link": BOTTOM,
    "viz": BOTTOM,
    "sim": BOTTOM,  # physics only: no link, no viz, no command line
    "process": BOTTOM | {"link", "viz", "sim"},  # what the sitl and autopilot processes share
    "sitl": BOTTOM | {"link", "viz", "sim", "process"},  # the simulator process, beside the autopilot
    "autopilot": BOTTOM | {"link", "viz", "sim", "process"},
    "trim_cli": BOTTOM | {"sim"},  # rlpilot trim: a verb on the physics
    "evaluate": BOTTOM | {"viz", "autopilot", "sim"},
    "rl": BOTTOM | {"viz", "evaluate", "autopilot", "sim"},
    "demo": BOTTOM | {"link", "viz", "evaluate", "autopilot", "sim"},
    "cli": BOTTOM,  # the verbs are imported by name (importlib), never as code
}
#: Third-party packages that only one rlpilot package may import.
OWNED = {"pymavlink": "link", "rerun": "viz"}
#: Third-party packages a package must never import.
FORBIDDEN = {
    "sim": {"stable_baselines3", "gymnasium", "torch", "argparse"},
    "process": {"stable_baselines3", "gymnasium", "torch"},
    "sitl": {"stable_baselines3", "gymnasium", "torch"},
    "autopilot": {"stable_baselines3", "gymnasium"},
    "link": {"stable_baselines3", "gymnasium", "torch"},
}


@dataclass(frozen=True)
class Import:
    module: str  # the importing module, dotted
    line: int
    target: str  # the imported module, dotted
    names: tuple[str, ...]  # names taken from it (from-imports)
    typing_only: bool = False  # under `if TYPE_CHECKING:`: for annotations, never run


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_of(module: str) -> str:
    """``rlpilot.sim.plant`` -> ``sim``; ``rlpilot.cli`` -> ``cli``; ``rlpilot`` -> ``rlpilot``;
    ``rlpilot.models`` (the registry) -> ``registry``; ``rlpilot.models.pitch.flight`` -> ``models``."""
    parts = module.split(".")
    if parts[:2] == ["rlpilot", "models"]:
        return "registry" if len(parts) == 2 else "models"
    return parts[1] if len(parts) > 1 else parts[0]


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PKG.rglob("*.py"))}


MODULES = modules()


def type_checking_imports(tree: ast.AST) -> set[int]:
    """The ids of the import nodes inside ``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``) bodies."""
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and (getattr(node.test, "id", None) == "TYPE_CHECKING"
                                         or getattr(node.test, "attr", None) == "TYPE_CHECKING"):
            found |= {id(n) for stmt in node.body for n in ast.walk(stmt)
                      if isinstance(n, (ast.Import, ast.ImportFrom))}
    return found


def imports_of(module: str, path: Path) -> list[Import]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    typing_only = type_checking_imports(tree)
    out = []
    for node in ast.walk(tree):
        tc = id(node) in typing_only
        if isinstance(node, ast.Import):
            out += [Import(module, node.lineno, a.name, (), tc) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base if is_pkg else base[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            names = tuple(a.name for a in node.names)
            # `from rlpilot import viz` imports the module rlpilot.viz
            subs = [n for n in names if f"{target}.{n}" in MODULES]
            for n in subs:
                out.append(Import(module, node.lineno, f"{target}.{n}", (), tc))
            rest = tuple(n for n in names if n not in subs)
            if rest or not subs:
                out.append(Import(module, node.lineno, target, rest, tc))
    return out


ALL_IMPORTS = [imp for m, p in MODULES.items() for imp in imports_of(m, p)]
INTERNAL = [i for i in ALL_IMPORTS if i.target == "rlpilot" or i.target.startswith("rlpilot.")]


def where(i: Import) -> str:
    return f"{i.module}:{i.line} imports {i.target}" + (f" ({', '.join(i.names)})" if i.names else "")


def test_the_parser_sees_the_packages_and_their_imports():
    pkgs = {package_of(m) for m in MODULES}
    assert {"sim", "sitl", "process", "autopilot", "rl", "evaluate", "link", "viz", "cli", "errors"} <= pkgs
    assert any(i.module == "rlpilot.rl.env" and i.target == "rlpilot.rl.task" for i in INTERNAL)
    assert any(i.target == "pymavlink" or i.target.startswith("pymavlink.") for i in ALL_IMPORTS)


def test_imports_between_packages_point_down():
    bad = []
    for i in INTERNAL:
        src, dst = package_of(i.module), package_of(i.target)
        if src == dst or src in ("rlpilot", "__main__") or dst == "rlpilot":
            continue  # the root package holds only __version__ (and the conditional env registration)
        if dst not in ALLOWED.get(src, set()):
            bad.append(where(i))
    assert not bad, "upward or sideways imports:\n" + "\n".join(bad)


@pytest.mark.parametrize("package,others", [
    ("sim", ("autopilot", "sitl", "process", "rl", "evaluate", "cli", "demo", "link", "viz", "trim_cli")),
    ("process", ("autopilot", "sitl", "rl", "evaluate", "cli", "demo")),
    ("sitl", ("autopilot", "rl", "evaluate", "cli", "demo")),  # the two processes meet over the wire
    ("autopilot", ("sitl", "rl", "evaluate", "cli", "demo")),
])
def test_lower_packages_never_import_the_upper_ones(package, others):
    bad = [where(i) for i in INTERNAL if package_of(i.module) == package and package_of(i.target) in others]
    assert not bad, "\n".join(bad)


def test_third_party_imports_stay_in_their_package():
    bad = []
    for i in ALL_IMPORTS:
        top = i.target.split(".")[0]
        src = package_of(i.module)
        if top in OWNED and src != OWNED[top]:
            bad.append(f"{where(i)}: only rlpilot.{OWNED[top]} may import {top}")
        if top in FORBIDDEN.get(src, ()):
            bad.append(f"{where(i)}: rlpilot.{src} must not import {top}")
    assert not bad, "\n".join(bad)


def test_no_engine_imports_a_model_package():
    """Engines reach a model through the registry (``rlpilot.models.get``), by name, never
    by importing its package: a new model is one package and one registry line."""
    bad = [where(i) for i in INTERNAL if package_of(i.target) == "models" and package_of(i.module) != "models"]
    assert not bad, "\n".join(bad)


def test_the_registry_imports_nothing_of_rlpilot():
    bad = [where(i) for i in INTERNAL if package_of(i.module) == "registry"]
    assert not bad, "\n".join(bad)


def test_nothing_imports_the_cli_but_the_entry_point():
    bad = [where(i) for i in INTERNAL if i.target == "rlpilot.cli"
           and i.module not in ("rlpilot.__main__", "rlpilot.cli")]
    assert not bad, "\n".join(bad)


def private_uses(module: str, path: Path) -> list[str]:
    """``from rlpilot.x import _name`` and ``alias._name`` on an imported rlpilot module."""
    found = []
    aliases: dict[str, str] = {}
    for i in imports_of(module, path):
        if not (i.target.startswith("rlpilot.") or i.target == "rlpilot") or i.target == module:
            continue
        found += [f"{where(i)}: private name {n}" for n in i.names if n.startswith("_") and not n.startswith("__")]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):  # names bound to rlpilot modules: `from rlpilot import viz as _v`
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            for a in node.names:
                full = f"{node.module}.{a.name}"
                if full in MODULES and full != module:
                    aliases[a.asname or a.name] = full
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.asname and a.name in MODULES and a.name != module:
                    aliases[a.asname] = a.name
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in aliases and node.attr.startswith("_") and not node.attr.startswith("__")):
            found.append(f"{module}:{node.lineno} uses {aliases[node.value.id]}.{node.attr}")
    return found


def test_no_private_names_across_modules():
    bad = [u for m, p in MODULES.items() for u in private_uses(m, p)]
    assert not bad, "\n".join(bad)


def test_no_import_cycles_between_packages():
    graph: dict[str, set[str]] = {}
    for i in INTERNAL:
        src, dst = package_of(i.module), package_of(i.target)
        if src != dst and src not in ("rlpilot", "__main__") and dst != "rlpilot":
            graph.setdefault(src, set()).add(dst)
    cycles = []

    def visit(node: str, path: list[str]) -> None:
        for nxt in sorted(graph.get(node, ())):
            if nxt in path:
                cycles.append(" -> ".join(path[path.index(nxt):] + [nxt]))
            elif len(path) < len(graph) + 1:
                visit(nxt, path + [nxt])

    for start in sorted(graph):
        visit(start, [start])
    assert not cycles, "import cycles between packages:\n" + "\n".join(sorted(set(cycles)))


def test_the_cycle_check_finds_a_cycle(tmp_path):
    """The checker itself: two packages importing each other are reported."""
    a = tmp_path / "rlpilot" / "a"
    a.mkdir(parents=True)
    (a / "__init__.py").write_text("from rlpilot.b import x\n")
    b = tmp_path / "rlpilot" / "b"
    b.mkdir()
    (b / "__init__.py").write_text("def f():\n    from rlpilot.a import y\n")
    src = imports_of("rlpilot.a", a / "__init__.py") + imports_of("rlpilot.b", b / "__init__.py")
    edges = {(package_of(i.module), package_of(i.target)) for i in src}
    assert ("a", "b") in edges and ("b", "a") in edges


def verb_modules() -> set[str]:
    """The modules ``rlpilot VERB`` runs (cli.VERBS), and the entry point itself."""
    from rlpilot.cli import VERBS

    return {m for m, _ in VERBS.values()} | {"rlpilot.cli", "rlpilot.__main__"}


def test_sim_is_physics_only():
    """sim imports neither the link (pymavlink), nor viz (rerun), nor a command line: the
    simulator process is rlpilot.sitl and ``rlpilot trim`` is rlpilot.trim_cli."""
    verbs = verb_modules()
    assert verbs and all(v in MODULES for v in verbs), sorted(v for v in verbs if v not in MODULES)
    bad = [where(i) for i in ALL_IMPORTS if package_of(i.module) == "sim"
           and (i.target.split(".")[0] in ("argparse", "pymavlink", "rerun")
                or any(i.target == m or i.target.startswith(m + ".")
                       for m in ("rlpilot.link", "rlpilot.viz", *verbs)))]
    assert not bad, "sim is physics only:\n" + "\n".join(bad)
    assert not any(m in verbs for m in MODULES if package_of(m) == "sim")


def module_of(target: str, mods) -> str | None:
    """The module an import names: ``rlpilot.sim.plant.Plant`` -> ``rlpilot.sim.plant``."""
    while target and target not in mods:
        target = target.rpartition(".")[0]
    return target or None


def file_edges(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Imports between the files of one package, lazy ones too, ``TYPE_CHECKING`` ones not.
    A package's ``__init__`` importing its own files is left out: Python runs the
    ``__init__`` before any of them, so the files' side of that pair is always there."""
    graph: dict[str, set[str]] = {}
    for m, p in mods.items():
        for i in imports_of(m, p):
            dst = module_of(i.target, mods)
            if (i.typing_only or dst is None or dst == m or package_of(dst) != package_of(m)
                    or (p.name == "__init__.py" and dst.startswith(m + "."))):
                continue
            graph.setdefault(m, set()).add(dst)
    return graph


def file_cycles(mods: dict[str, Path]) -> list[str]:
    graph = file_edges(mods)
    cycles, done = set(), set()

    def visit(node: str, path: list[str]) -> None:
        for nxt in sorted(graph.get(node, ())):
            if nxt in path:
                ring = path[path.index(nxt):]
                k = ring.index(min(ring))  # one spelling per circle
                ring = ring[k:] + ring[:k]
                cycles.add(" -> ".join(ring + [ring[0]]))
            elif nxt not in done:
                visit(nxt, path + [nxt])
        done.add(node)

    for start in sorted(graph):
        if start not in done:
            visit(start, [start])
    return sorted(cycles)


def test_no_import_circles_between_the_files_of_a_package():
    cycles = file_cycles(MODULES)
    assert not cycles, ("file-level import circles (move the shared piece to where it belongs; "
                        "imports under TYPE_CHECKING do not count):\n" + "\n".join(cycles))


def test_the_file_circle_check_finds_a_circle(tmp_path):
    """A lazy import closes a circle; a ``TYPE_CHECKING`` one and an ``__init__`` over its
    own files do not; files of two packages are the package rule's business."""
    pkg = tmp_path / "rlpilot" / "p"
    pkg.mkdir(parents=True)
    files = {
        "__init__": "from rlpilot.p.a import f\n",
        "a": "from rlpilot.p.b import g\nfrom rlpilot.p import c\ndef f():\n    return g()\n",
        "b": "def g():\n    from rlpilot.p.a import f\n    return f\n",
        "c": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from rlpilot.p.a import f\n"
             "from rlpilot.p import x\n",
        "x": "from rlpilot.q import y\n",
    }
    mods = {}
    for name, text in files.items():
        (pkg / f"{name}.py").write_text(text)
        mods["rlpilot.p" if name == "__init__" else f"rlpilot.p.{name}"] = pkg / f"{name}.py"
    assert file_cycles(mods) == ["rlpilot.p.a -> rlpilot.p.b -> rlpilot.p.a"]
    assert file_edges(mods)["rlpilot.p.c"] == {"rlpilot.p"}  # `from rlpilot.p import x`: x is no file here
    (pkg / "b.py").write_text("def g():\n    return 1\n")
    assert file_cycles(mods) == []


def test_no_module_is_over_400_lines():
    long = {m: n for m, p in MODULES.items()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines (split them along their jobs): {long}"


HEAVY = ("gymnasium", "stable_baselines3", "torch")


@pytest.mark.parametrize("modules_", [
    ("rlpilot",),
    ("rlpilot.autopilot.service",),
    ("rlpilot.sitl.cli",),
    ("rlpilot.autopilot.service", "rlpilot.sitl.cli", "rlpilot.link.gcs", "rlpilot.cli"),
])
def test_the_flight_processes_import_no_learning_stack(modules_):
    code = ("import importlib, json, sys\n"
            f"for m in {list(modules_)!r}: importlib.import_module(m)\n"
            f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) == [], f"{modules_} imported {r.stdout.strip()}"


@pytest.mark.parametrize("verb", ["autopilot", "sitl"])
def test_verb_help_imports_no_learning_stack(verb):
    """``python -X importtime -m rlpilot VERB --help``: the import log names none of them."""
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "rlpilot", verb, "--help"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    imported = {line.rsplit("|", 1)[-1].strip() for line in r.stderr.splitlines() if line.startswith("import time:")}
    assert "rlpilot" in imported  # the log is the one we think it is
    heavy = sorted(m for m in imported if m.split(".")[0] in HEAVY)
    assert not heavy, f"rlpilot {verb} --help imported {heavy[:5]}"


def test_gym_make_works_after_import_rlpilot_rl_and_by_module_prefix():
    code = ("import gymnasium as gym\n"
            "e1 = gym.make('rlpilot.rl:rlpilot/Pitch-v0')\n"
            "import rlpilot.rl\n"
            "e2 = gym.make('rlpilot/Pitch-v0')\n"
            "print(type(e1.unwrapped).__name__, type(e2.unwrapped).__name__)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["AircraftEnv", "AircraftEnv"]


def test_import_rlpilot_after_gymnasium_registers_the_env():
    code = ("import gymnasium as gym, rlpilot\n"
            "print(type(gym.make('rlpilot/Pitch-v0').unwrapped).__name__)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "AircraftEnv"
