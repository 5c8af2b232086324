"""The project's own documentation holds what the code, the tests and the README say it holds.

Every ``docs/FILE.md LABEL`` cited in the repository's code, tests, benchmarks and Markdown names a section that
exists (a heading ``## LABEL``), and every ``--flag`` the README's command table shows is a flag of that command.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CITE = re.compile(r"docs/([a-z_]+)\.md\s+([A-Z]\d+)")
SOURCES = [p for pattern in ("pneuforce/**/*.py", "tests/*.py", "benchmarks/*.py", "*.md", "docs/*.md")
           for p in ROOT.glob(pattern) if "vendor" not in p.parts]


def _citations():
    found = {}
    for p in SOURCES:
        for m in CITE.finditer(p.read_text(encoding="utf-8")):
            found.setdefault((m.group(1), m.group(2)), p.relative_to(ROOT))
    return found


def test_the_citations_are_many():
    assert len(_citations()) >= 20  # the check has something to check


@pytest.mark.parametrize("doc, label", sorted(_citations()))
def test_every_cited_docs_section_exists(doc, label):
    text = (ROOT / "docs" / f"{doc}.md").read_text(encoding="utf-8")
    assert re.search(rf"^##\s+{label}\b", text, re.M), f"docs/{doc}.md has no section {label}"


def _readme_commands():
    rows = []
    for line in (ROOT / "README.md").read_text(encoding="utf-8").splitlines():
        m = re.match(r"\|\s*`pneuforce ([a-z-]+)(?: ([a-z-]+))?([^`]*)`", line)
        if m:
            rows.append((m.group(1), m.group(2) if m.group(2) in ("list", "show") else None,
                         sorted(set(re.findall(r"--[a-z][a-z-]*", m.group(3))))))
    return rows


def _flags(command, sub):
    import argparse

    from pneuforce.app.cli import build_parser

    def subparsers(p):
        return next(a for a in p._actions if isinstance(a, argparse._SubParsersAction)).choices

    p = subparsers(build_parser())[command]
    if sub:
        p = subparsers(p)[sub]
    return {s for a in p._actions for s in a.option_strings}


def test_the_readme_table_is_read():
    assert len(_readme_commands()) >= 12


@pytest.mark.parametrize("command, sub, flags", _readme_commands(), ids=lambda v: str(v))
def test_every_readme_flag_exists(command, sub, flags):
    missing = set(flags) - _flags(command, sub)
    assert not missing, f"README shows pneuforce {command} {' '.join(sorted(missing))}, which it does not take"


def test_the_cli_reference_is_the_parser():
    """docs/cli.md is generated from the parser (issue 44): regenerate it with
    ``python -c "from pneuforce.app.cli_docs import cli_markdown; open('docs/cli.md','w').write(cli_markdown())"``."""
    from pneuforce.app.cli_docs import cli_markdown

    assert (ROOT / "docs" / "cli.md").read_text(encoding="utf-8") == cli_markdown(), "docs/cli.md is stale"


def test_every_command_takes_json():
    from pneuforce.app.cli_docs import commands

    missing = [name for name, p in commands().items() if "--json" not in {s for a in p._actions
                                                                          for s in a.option_strings}]
    assert not missing, missing


def test_every_command_is_in_the_readme():
    from pneuforce.app.cli_docs import commands

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    missing = [name for name in commands() if f"`pneuforce {name.split()[0]}" not in readme]
    assert not missing, missing


def test_the_readmes_python_example_runs():
    """README "Ten lines of Python", as printed: run, and its figures checked against the documented ones."""
    import re

    import matplotlib

    matplotlib.use("Agg")
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    code = re.search(r"## Ten lines of Python\n\n```python\n(.*?)```", text, re.S).group(1)
    assert len(code.strip().splitlines()) <= 10
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)  # the README's own example
    res, loop = ns["res"], ns["loop"]
    assert abs(res.summary()["final_force_N"] - 1000.0) < 15.0  # the PI holds the 1 kN step within 1.5 %
    m = ns["pf"].loop_margins(loop.L)
    assert 10.0 < m.gain_margin_db < 30.0 and 60.0 < m.phase_margin_deg < 100.0


def test_the_architecture_picture_is_drawn_from_the_source(tmp_path):
    """docs/studies/import_graph.py, as shipped, on the tree as it is: every arrow it draws points down the layers
    (the rule tests/test_architecture.py holds module by module), and it draws a PNG."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "docs" / "studies" / "import_graph.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    edges, sizes = study.edges()
    assert edges and all(study.ROOMS.index(a) > study.ROOMS.index(b) for a, b in edges), edges
    assert sizes["design"] >= 3 and sizes["app"] > 10
    out = study.main(tmp_path / "a.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
