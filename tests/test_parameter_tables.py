"""The README parameter tables are generated from the node specs and up to date, and every node
module's spec has its table in its package's README (regenerate: python -m scoop_node.docs --update
scoop_*/README.md)."""

from __future__ import annotations

import ast
import pathlib

from scoop_node.docs import render

ROOT = pathlib.Path(__file__).resolve().parents[1]
READMES = sorted(ROOT.glob("scoop_*/README.md"))


def _specs(package: pathlib.Path) -> set[str]:
    """module:NAME of every module-level *PARAMETERS tuple in a package's node modules."""
    out = set()
    for path in sorted((package / package.name).glob("*_node.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Tuple):
                for target in node.targets:
                    if (
                        isinstance(target, ast.Name)
                        and target.id.endswith("PARAMETERS")
                        and not target.id.startswith("_")
                    ):
                        out.add(f"{package.name}.{path.stem}:{target.id}")
    return out


def test_every_package_has_a_readme():
    packages = {p.parent.name for p in ROOT.glob("scoop_*/package.xml")}
    assert packages == {p.parent.name for p in READMES}


def test_the_committed_tables_are_the_generated_ones():
    stale = [str(p.relative_to(ROOT)) for p in READMES if render(p.read_text()) != p.read_text()]
    assert not stale, (
        f"stale parameter tables in {stale}: run python -m scoop_node.docs --update scoop_*/README.md"
    )


def test_every_node_spec_has_its_table_in_its_package_readme():
    for readme in READMES:
        text = readme.read_text()
        missing = [ref for ref in _specs(readme.parent) if f"<!-- parameters: {ref} -->" not in text]
        assert not missing, f"{readme.relative_to(ROOT)} lacks the tables of {missing}"
