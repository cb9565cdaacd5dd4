"""pyproject.toml declares every third-party import (rlpilot/ in its dependencies or, for
``rlpilot tune``, the ``[tune]`` extra; tests/ and tools/ in ``[dev]``), as version ranges,
not pins; requirements.txt's exact pins (what ``make`` installs) lie in those ranges; and
tests/needs_extra.py names the extra that really installs each module it knows."""

from __future__ import annotations

import ast
import functools
import importlib.metadata
import re
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from needs_extra import EXTRA_OF

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
#: the files of rlpilot/ that may import an extra's packages (the verb that needs it says so)
EXTRA_FILES = {"tune": {"rlpilot/rl/tune.py"}, "onnx": {"rlpilot/autopilot/onnx_policy.py"},
               "jsbsim": {"rlpilot/sim/sixdof/fdm.py"}}  # the 6-DOF model: jsbsim imported in one file
#: import name -> distribution where they differ, for a module not installed here
NOT_INSTALLED_NAMES = {"yaml": "pyyaml", "psycopg2": "psycopg2-binary", "pytest_timeout": "pytest-timeout",
                       "rerun": "rerun-sdk", "stable_baselines3": "stable-baselines3", "sbx": "sbx-rl"}
#: extras no test needs, each imported only by the tools named (a peer a benchmark measures)
BENCH_ONLY = {"sbx": {"tools/bench_train.py"}}


@functools.cache
def installed_distributions() -> dict[str, list[str]]:
    """Top-level module -> the installed distributions providing it (read once: it walks
    every installed package's file list)."""
    return importlib.metadata.packages_distributions()


def dist_of(module: str) -> str:
    found = installed_distributions().get(module)
    return canonicalize_name(found[0] if found else NOT_INSTALLED_NAMES.get(module, module))


def requirements(extra: str | None = None) -> dict[str, Requirement]:
    reqs = PROJECT["dependencies"] if extra is None else PROJECT["optional-dependencies"][extra]
    return {canonicalize_name(r.name): r for r in map(Requirement, reqs)}


def extra_closure(extra: str) -> set[str]:
    """The distributions an extra installs beyond the core, its own ``rlpilot[...]`` included."""
    out: set[str] = set()
    for name, r in requirements(extra).items():
        out |= set().union(*(extra_closure(e) for e in r.extras)) if name == "rlpilot" else {name}
    return out


def third_party_imports(folder: str) -> dict[str, set[str]]:
    """Top-level module -> the files that import it (every import statement, lazy ones in
    functions too), leaving out the standard library and the repository's own modules."""
    local = ({"rlpilot", "tests", "__future__"} | {p.stem for d in ("tests", "tools") for p in (ROOT / d).glob("*.py")}
             | {p.name for p in (ROOT / "tests").iterdir() if (p / "__init__.py").exists()})
    out: dict[str, set[str]] = {}
    for path in sorted((ROOT / folder).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for top in {n.split(".")[0] for n in names}:
                if top not in sys.stdlib_module_names and top not in local:
                    out.setdefault(top, set()).add(path.relative_to(ROOT).as_posix())
    return out


def test_every_import_of_rlpilot_is_a_dependency_or_its_verbs_extra():
    core = set(requirements())
    imports = third_party_imports("rlpilot")
    assert {"numpy", "torch", "fastcrc", "pyarrow", "optuna"} <= set(imports)  # the scan sees them
    for module, files in imports.items():
        dist = dist_of(module)
        if dist in core:
            continue
        extras = [e for e, allowed in EXTRA_FILES.items() if dist in requirements(e) and files <= allowed]
        assert extras, f"{module} ({dist}), imported by {sorted(files)}: not in pyproject.toml's dependencies"


def test_every_import_of_the_tests_and_tools_is_in_the_dev_extra():
    have = set(requirements()) | extra_closure("dev")
    for folder in ("tests", "tools"):
        for module, files in third_party_imports(folder).items():
            bench = [e for e, allowed in BENCH_ONLY.items() if dist_of(module) in requirements(e) and files <= allowed]
            assert dist_of(module) in have or bench, f"{module}, imported by {sorted(files)}: not in rlpilot[dev]"
    assert {"pytest-timeout", "optuna", "mavproxy", "mavsdk", "jsbsim"} <= have  # plugins and executables too


def test_the_extras_the_tests_name_are_the_ones_that_install_the_module():
    for module, extra in EXTRA_OF.items():
        assert dist_of(module) in extra_closure(extra), (module, extra)


@pytest.mark.parametrize("extra", [None, *PROJECT["optional-dependencies"]])
def test_versions_are_ranges_not_pins(extra):
    for name, r in requirements(extra).items():
        if name == "rlpilot":
            continue
        ops = {s.operator for s in r.specifier}
        assert ">=" in ops and not ops & {"==", "===", "~="}, f"{r}: expected a range with a lower bound"


def test_requirements_txt_pins_lie_in_pyprojects_ranges():
    pins = dict(re.findall(r"^([A-Za-z0-9_.-]+)==(\S+)", (ROOT / "requirements.txt").read_text(), re.M))
    pins = {canonicalize_name(k): v for k, v in pins.items()}
    declared = {**requirements(), **{k: v for e in PROJECT["optional-dependencies"] for k, v in requirements(e).items()}}
    # not pinned themselves: make installs them as a pinned parent's dependency
    by_parent = {"fastcrc": "pymavlink", "pyarrow": "rerun-sdk", "packaging": "pytest"}
    for name, parent in by_parent.items():
        assert parent in pins and name in {canonicalize_name(Requirement(r).name)
                                           for r in importlib.metadata.requires(parent) or ()}, (name, parent)
    bench = {d for e in BENCH_ONLY for d in requirements(e)}  # not installed by make: a benchmark's peer
    assert set(declared) - {"rlpilot", *by_parent, *bench} <= set(pins)
    for name, r in declared.items():
        if name in pins:
            assert r.specifier.contains(pins[name], prereleases=True), f"requirements.txt {name}=={pins[name]} vs {r}"
    first = next(ln for ln in (ROOT / "requirements.txt").read_text().splitlines() if ln and not ln.startswith("#"))
    assert first.startswith("torch=="), first  # the CPU build of torch first
