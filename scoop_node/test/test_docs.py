"""The README tables are generated from the specs, and a stale one is found."""

from __future__ import annotations

from scoop_node import Param
from scoop_node.docs import main, markdown_table, render

SPEC = (
    Param("rate", "float", 10.0, "publication rate, Hz", range=(0.1, 100.0)),
    Param("mode", "str", "fast", "how to run | quickly", choices=("fast", "slow"), read_only=True),
    Param("pose", "float[]", [0.0, 1.5], "a point, m", length=2),
)


def test_the_table_has_one_row_per_parameter_with_its_valid_values():
    lines = markdown_table(SPEC).splitlines()
    assert lines[0].startswith("| parameter | type | default |") and len(lines) == 5
    assert lines[2] == "| `rate` | float | `10.0` | in [0.1, 100.0] |  | publication rate, Hz |"
    assert lines[3] == '| `mode` | str | `"fast"` | one of fast, slow | yes | how to run \\| quickly |'
    assert lines[4] == "| `pose` | float[] | `[0.0, 1.5]` | 2 values |  | a point, m |"


def test_a_marked_block_is_regenerated_and_check_finds_it_stale(tmp_path):
    ref = f"{__name__}:SPEC"
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n<!-- parameters: {ref} -->\nold\n<!-- end parameters -->\n\nafter\n")
    assert main(["--check", str(readme)]) == 1
    assert main(["--update", str(readme)]) == 0
    text = readme.read_text()
    assert "`rate`" in text and "old" not in text and text.endswith("after\n")
    assert render(text) == text and main(["--check", str(readme)]) == 0


def test_an_unknown_spec_is_an_error_not_a_table(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("<!-- parameters: no_such_module:SPEC -->\n<!-- end parameters -->\n")
    assert main(["--check", str(readme)]) == 2
