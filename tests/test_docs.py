"""The documentation: the site builds strictly (every page in the nav, every link and
anchor resolves, the API reference renders from the docstrings), the results tables are
what their committed JSON says, the README stays short and its links resolve."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import unicodedata

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import render_docs  # noqa: E402

README = ROOT / "README.md"


def test_the_site_builds_strictly(tmp_path):
    import mkdocs  # noqa: F401  (missing: one line naming rlpilot[docs], tests/needs_extra.py)

    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, NO_MKDOCS_2_WARNING="1"))
    assert r.returncode == 0, r.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text(encoding="utf-8")
    for name in ("by_id", "register", "load_policy", "run_scenario", "summarise"):  # the docstrings were read
        assert 'id="rlpilot.' in api and name in api, name
    wire = (tmp_path / "site" / "wire" / "index.html").read_text(encoding="utf-8")
    assert "Who is who" in wire and "The simulator link" in wire  # rlpilot/link/README.md, included


def test_the_results_tables_are_what_their_json_says():
    pages = render_docs.rendered_pages()
    assert README in pages and ROOT / "docs" / "results.md" in pages
    stale = [str(p.relative_to(ROOT)) for p, (old, new) in pages.items() if old != new]
    assert not stale, f"tables differ from docs/results/*.json (python tools/render_docs.py): {stale}"


def test_the_check_sees_a_changed_figure(tmp_path):
    text = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    tampered = text.replace("| rise time (s) | 0.598", "| rise time (s) | 0.597", 1)
    assert tampered != text
    new = render_docs.BLOCK.sub(lambda m: m.group(1) + render_docs.render(m.group("name")) + m.group(4), tampered)
    assert new == text


def test_the_readme_is_at_most_250_lines():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 250


def slugify(heading: str) -> str:
    """The anchor Python-Markdown's toc extension (MkDocs' default) gives a heading."""
    text = unicodedata.normalize("NFKD", heading).encode("ascii", "ignore").decode("ascii")
    return re.sub(r"[-\s]+", "-", re.sub(r"[^\w\s-]", "", text).strip().lower())


def anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
    return {slugify(re.sub(r"[`*]", "", h)) for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}


def test_the_readme_links_resolve():
    links = re.findall(r"\]\(([^)#\s]+)(?:#([^)\s]+))?\)", README.read_text(encoding="utf-8"))
    local = [(f, a) for f, a in links if not f.startswith(("http://", "https://"))]
    assert len(local) >= 10
    bad = [f"{f}#{a}" if a else f for f, a in local
           if not (ROOT / f).exists() or (a and a not in anchors(ROOT / f))]
    assert not bad, f"README links that do not resolve: {bad}"


#: Phrases that date a result by other work instead of by its day (the experiments log
#: dates every entry; the other pages say what is true now).
RELATIVE = re.compile(r"\b(since then|this session|previous session|no longer|this release|until now|"
                      r"at first|the next measurement|before this change|as before|than before)\b", re.I)


def test_no_page_dates_a_result_relative_to_other_work():
    pages = [README, ROOT / "rlpilot" / "link" / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    bad = [f"{p.relative_to(ROOT)}:{i}: {m.group(0)!r}" for p in pages
           for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) for m in RELATIVE.finditer(line)]
    assert not bad, "\n".join(bad)
