"""scoop_collect's command line: bad values exit 2 with one sentence before any file is written."""

from __future__ import annotations

import pytest

from scoop_model.collect import main, parser


@pytest.mark.parametrize(
    "flags",
    [
        ["--terrains", "abc"],
        ["--terrains", "99-3"],
        ["--terrains", "500"],
        ["--terrains", "1,,2"],
        ["--width", "-10"],
        ["--width", "0", "--height", "0"],
        ["--height", "5000"],
        ["--scoops", "-5"],
        ["--scoops", "0"],
        ["--workers", "0"],
        ["--workers", "-1"],
        ["--seed", "-1"],
    ],
)
def test_bad_values_exit_2_and_write_nothing(flags, tmp_path, capsys):
    out = tmp_path / "db"
    with pytest.raises(SystemExit) as exit_:
        main(["--db", "test", "--out", str(out), *flags])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("scoop_collect: error: argument " + flags[0]), err
    assert not out.exists()


def test_an_output_folder_that_cannot_be_made(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--db", "test", "--out", "/dev/null/x", "--scoops", "1"])
    assert exit_.value.code == 2 and "--out: cannot create /dev/null/x" in capsys.readouterr().err


def test_terrain_ranges_parse():
    args = parser().parse_args(["--db", "offline", "--out", "x", "--terrains", "0-2,7,2"])
    assert args.terrains == [0, 1, 2, 7]
