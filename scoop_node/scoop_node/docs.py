"""The README parameter tables, generated from the node specs.

A README marks where a node's table goes; the text between the markers is generated::

    <!-- parameters: scoop_planner.trajectory_node:PARAMETERS -->
    | parameter | type | default | valid values | read-only | description |
    ...
    <!-- end parameters -->

Usage::

    python -m scoop_node.docs --markdown scoop_planner.trajectory_node:PARAMETERS   # print one table
    python -m scoop_node.docs --update */README.md     # regenerate every marked table in place
    python -m scoop_node.docs --check */README.md      # exit 1 naming the stale files

The spec is named by ``module:attribute`` and imported by name when the tool runs, so this
package depends on none of the packages whose nodes it documents.
"""

from __future__ import annotations

import argparse
import importlib
import pathlib
import re
import sys
from collections.abc import Sequence

from scoop_node.errors import ParameterError
from scoop_node.params import Param, format_value

_BLOCK = re.compile(
    r"(?P<open><!-- parameters: (?P<ref>[\w.]+:\w+) -->\n)(?P<body>.*?)(?P<close><!-- end parameters -->)",
    re.S,
)
HEADER = "| parameter | type | default | valid values | read-only | description |\n| --- | --- | --- | --- | --- | --- |\n"


def load_spec(ref: str) -> Sequence[Param]:
    """The spec named ``module:attribute`` (a tuple of Param).

    Raises:
        ParameterError: the name does not give a sequence of Param.
    """
    module, _, attr = ref.partition(":")
    try:
        spec = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ParameterError(f"no parameter spec {ref}: {exc}") from None
    if not all(isinstance(p, Param) for p in spec):
        raise ParameterError(f"{ref} is not a sequence of scoop_node.Param")
    return spec


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(spec: Sequence[Param]) -> str:
    """The Markdown table of a spec: one row per parameter, in spec order."""
    rows = [
        f"| `{p.name}` | {p.kind} | `{_cell(format_value(p.value()))}` | {_cell(p.constraints()) or '-'} "
        f"| {'yes' if p.read_only else ''} | {_cell(p.description)} |\n"
        for p in spec
    ]
    return HEADER + "".join(rows)


def render(text: str) -> str:
    """``text`` with every marked table regenerated."""
    return _BLOCK.sub(lambda m: m["open"] + markdown_table(load_spec(m["ref"])) + m["close"], text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scoop_node.docs", description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--markdown", metavar="MODULE:ATTR", help="print the table of one spec")
    group.add_argument("--update", nargs="+", metavar="README", help="regenerate the marked tables in place")
    group.add_argument("--check", nargs="+", metavar="README", help="exit 1 if a marked table is stale")
    a = parser.parse_args(argv)
    try:
        if a.markdown:
            sys.stdout.write(markdown_table(load_spec(a.markdown)))
            return 0
        stale = []
        for name in a.update or a.check:
            path = pathlib.Path(name)
            text = path.read_text()
            new = render(text)
            if new != text:
                stale.append(name)
                if a.update:
                    path.write_text(new)
    except (ParameterError, OSError) as exc:
        print(f"scoop_node.docs: {exc}", file=sys.stderr)
        return 2
    if a.check and stale:
        print(
            f"stale parameter tables in {', '.join(stale)}: run python -m scoop_node.docs --update",
            file=sys.stderr,
        )
        return 1
    if a.update and stale:
        print(f"updated {', '.join(stale)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
