"""Dead code: every public function and method of rlpilot/ is named somewhere in the tree
(rlpilot/, tests/, tools/) besides its own ``def``. A name check, as vulture's, so a name
reused elsewhere hides one; what it finds is dead for sure."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


#: Public methods that nothing in the tree names because a library calls them by name.
LIBRARY_HOOKS = {
    "repr_int", "repr_bytes", "repr_instance",  # reprlib.Repr dispatches on "repr_" + type name
    "step_async", "step_wait", "get_attr", "set_attr", "env_method", "env_is_wrapped",  # SB3's VecEnv
}


def names_used(tree: ast.AST) -> set[str]:
    """Every name a file mentions: variables, attributes, imported names, identifier strings
    (``getattr(obj, "name")``, the verbs' module table)."""
    out = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Name):
            out.add(n.id)
        elif isinstance(n, ast.Attribute):
            out.add(n.attr)
        elif isinstance(n, ast.alias):
            out.add(n.name.rsplit(".", 1)[-1])
        elif isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value.isidentifier():
            out.add(n.value)
    return out


def unnamed_defs(package_files: list[Path], other_files: list[Path], root: Path = ROOT) -> list[str]:
    """Public functions and methods of ``package_files`` whose name appears nowhere in the
    tree but in their own ``def`` (dead code: a name check, so a reused name hides one)."""
    trees = {p: ast.parse(p.read_text(encoding="utf-8")) for p in {*package_files, *other_files}}
    used = set().union(*(names_used(t) for t in trees.values()))
    found = []
    for p in package_files:
        for n in ast.walk(trees[p]):
            if (isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and not n.name.startswith("_")
                    and n.name not in used and n.name not in LIBRARY_HOOKS):
                found.append(f"{p.relative_to(root)}:{n.lineno} {n.name}")
    return found


def test_every_public_function_is_named_somewhere():
    """Nothing in rlpilot/, tests/ or tools/ calls it: delete it (the link's ``local_url``
    and ``receive_until`` were such)."""
    others = [p for d in ("tests", "tools") for p in sorted((ROOT / d).rglob("*.py"))]
    dead = unnamed_defs(sorted((ROOT / "rlpilot").rglob("*.py")), others)
    assert not dead, "public functions nothing names:\n" + "\n".join(dead)


def test_the_dead_code_check_finds_an_unnamed_function(tmp_path):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("class C:\n    def used(self):\n        pass\n    def unused(self):\n        pass\n"
                 "def called_by_name():\n    pass\n")
    b.write_text("C().used()\ngetattr(m, 'called_by_name')()\n")
    assert unnamed_defs([a], [b], tmp_path) == ["a.py:4 unused"]
