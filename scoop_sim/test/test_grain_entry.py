"""How a grain the blade meets gets past the side walls: the two rules of Grains.enters and the
soil constant that picks one."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_sim.errors import InvalidSoilParamsError
from scoop_sim.grains import GRAIN_ENTRY_RULES, Grains
from scoop_sim.soil_params import SOIL_PARAMS, SoilParams

W = 0.08  # m, the opening's width


def _grains(d: list[float]) -> Grains:
    n = len(d)
    z = np.zeros(n)
    i = np.zeros(n, dtype=int)
    return Grains(z, z, z, np.asarray(d, float), i, i, i, np.zeros(n, bool), np.ones(n), np.ones(n, bool))


def test_a_stone_straddling_a_wall_enters_only_by_the_centre_rule():
    g = _grains([0.07, 0.07, 0.07, 0.07, 0.085])
    lateral = np.array([0.0, 0.004, 0.02, 0.045, 0.0])  # centred; 4 mm off; straddling; outside; too wide
    idx = np.arange(g.n)
    inflow = np.ones(g.n)
    clear = g.enters(idx, lateral, inflow, W, "clear")
    centre = g.enters(idx, lateral, inflow, W, "centre")
    np.testing.assert_array_equal(clear, [True, True, False, False, False])  # only within 5 mm
    np.testing.assert_array_equal(centre, [True, True, True, False, False])
    assert g.enters(idx, lateral, inflow, W).tolist() == clear.tolist()  # "clear" is the default


def test_small_grains_get_the_same_band_by_both_rules_while_it_clears_the_walls():
    g = _grains([0.02] * 4)
    lateral = np.array([0.0, 0.015, 0.025, 0.035])
    idx, inflow = np.arange(g.n), np.full(g.n, 0.4)  # band half-width 0.016 + 0.01
    assert g.enters(idx, lateral, inflow, W, "clear").tolist() == [True, True, True, False]
    assert g.enters(idx, lateral, inflow, W, "centre").tolist() == [True, True, True, False]


def test_the_rule_is_a_checked_soil_constant():
    assert SOIL_PARAMS.grain_entry == "centre" and set(GRAIN_ENTRY_RULES) == {"clear", "centre"}
    with pytest.raises(InvalidSoilParamsError, match="clear, centre"):
        SoilParams(grain_entry="sideways")
    with pytest.raises(ValueError, match="unknown grain entry rule"):
        _grains([0.02]).enters(np.arange(1), np.zeros(1), np.ones(1), W, "sideways")


def test_overrides_parse_by_the_fields_type_and_name_the_valid_fields():
    p = SOIL_PARAMS.with_overrides(
        {"grain_entry": "clear", "capture_efficiency": "0.5", "settle_margin": "10"}
    )
    assert (p.grain_entry, p.capture_efficiency, p.settle_margin) == ("clear", 0.5, 10)
    assert SOIL_PARAMS.grain_entry == "centre"  # a copy
    with pytest.raises(InvalidSoilParamsError, match="valid: gravity"):
        SOIL_PARAMS.with_overrides({"no_such": "1"})
    with pytest.raises(InvalidSoilParamsError, match="wants a float"):
        SOIL_PARAMS.with_overrides({"capture_efficiency": "abc"})


def test_booleans_parse_from_text_and_anything_else_is_refused():
    assert SOIL_PARAMS.with_overrides({"stone_interlock": "true"}).stone_interlock is True
    assert SOIL_PARAMS.with_overrides({"stone_interlock": "False"}).stone_interlock is False
    with pytest.raises(InvalidSoilParamsError, match="wants a bool"):
        SOIL_PARAMS.with_overrides({"stone_interlock": "maybe"})
