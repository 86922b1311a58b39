"""argparse range types: out-of-range, non-finite and malformed values are one-sentence errors."""

from __future__ import annotations

import argparse

import pytest

from scoop_model.cli_args import float_in, int_in


def test_int_in():
    parse = int_in(0, 10)
    assert parse("0") == 0 and parse("10") == 10
    for bad in ("-1", "11", "1.5", "abc", ""):
        with pytest.raises(argparse.ArgumentTypeError, match=r"\[0, 10\]"):
            parse(bad)


def test_float_in_refuses_non_finite_and_open_bounds():
    parse = float_in(0.0, 1.0, low_open=True)
    assert parse("1") == 1.0 and parse("1e-9") == 1e-9
    for bad in ("0", "-0.5", "1.01", "nan", "inf", "-inf", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match=r"\(0, 1\]"):
            parse(bad)
    assert float_in(None, None)("-3") == -3.0


def test_an_argparse_error_is_exit_2(capsys):
    ap = argparse.ArgumentParser(prog="p")
    ap.add_argument("--n", type=int_in(1, 5))
    with pytest.raises(SystemExit) as exit_:
        ap.parse_args(["--n", "9"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == "p: error: argument --n: 9 is outside [1, 5]"
