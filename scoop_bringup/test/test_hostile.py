"""The hostile-message generator: type-valid values, and what counts as nonsense."""

from __future__ import annotations

import math
import random

from scoop_bringup.hostile import OVERSIZED, hostile_message, is_nonsense
from scoop_bringup.message_fill import interface_types


def test_every_interface_gets_type_valid_nonsense():
    rng = random.Random(0)
    types = interface_types()
    requests = [t.Request for t in types["srv"]] + [t.Goal for t in types["action"]] + types["msg"]
    nonsense = 0
    for cls in requests:
        for _ in range(20):
            msg = hostile_message(cls(), rng)  # rosidl's setters check every type and range
            nonsense += is_nonsense(msg)
    assert nonsense >= 0.5 * 20 * len(requests)


def test_is_nonsense():
    assert is_nonsense(math.nan) and is_nonsense(-math.inf) and is_nonsense(1e308)
    assert is_nonsense([0.0] * OVERSIZED) and is_nonsense("x" * 20_000) and is_nonsense([1.0, math.nan])
    assert not is_nonsense(0.05) and not is_nonsense("base_link") and not is_nonsense([1, 2, 3])
