"""The README stays a newcomer's page: at most 300 lines, every page of docs/ reachable from it,
and no link in it or in docs/ that points at nothing."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def links(page: Path) -> list[Path]:
    return [(page.parent / target).resolve() for target in LINK.findall(page.read_text())
            if "://" not in target]


def test_the_readme_is_short_and_links_every_page_of_docs():
    readme = ROOT / "README.md"
    assert readme.read_text().count("\n") <= 300
    linked = set(links(readme))
    pages = {p.resolve() for p in (ROOT / "docs").rglob("*.md")}
    assert pages and not pages - linked, f"pages the README does not link: {sorted(str(p) for p in pages - linked)}"


def test_every_relative_link_points_at_a_file():
    for page in [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")]:
        missing = [str(p) for p in links(page) if not p.exists()]
        assert not missing, f"{page.relative_to(ROOT)} links to nothing: {missing}"


def test_the_field_reference_is_what_the_settings_declare():
    """docs/experiment-fields.md is `evofarm presets --fields`: a field added, removed or
    redocumented in code and not regenerated there fails here (`make docs` writes it)."""
    from evofarm.common.experiment import field_reference

    assert (ROOT / "docs" / "experiment-fields.md").read_text() == field_reference(), \
        "docs/experiment-fields.md is stale: run `make docs`"


def test_the_hidden_layer_table_is_what_its_runs_give():
    """docs/neural-walkers.md's hidden-layer table and tests are what
    docs/neural-walkers-hidden-table.py prints from the runs' rows: a row added to the jsonl and
    not carried into the page fails here."""
    import contextlib
    import io
    import runpy

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        runpy.run_path(str(ROOT / "docs" / "neural-walkers-hidden-table.py"), run_name="__main__")
    page = (ROOT / "docs" / "neural-walkers.md").read_text()
    printed = [line for line in out.getvalue().splitlines() if line.strip()]
    assert len(printed) >= 10
    stale = [line for line in printed if line not in page]
    assert not stale, f"docs/neural-walkers.md lacks what the script prints now: {stale}"
