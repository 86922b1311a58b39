"""tools/env.sh exports the simulator's reference numeric profile and keeps a value the user set."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from scoop_sim.numeric_profile import REFERENCE_ENV

ENV_SH = Path(__file__).resolve().parents[1] / "tools" / "env.sh"


def _sourced(env: dict[str, str]) -> dict[str, str]:
    names = " ".join(f'"${{{k}-<unset>}}"' for k in REFERENCE_ENV)
    out = subprocess.run(
        ["bash", "-c", f'source "{ENV_SH}" && printf "%s\\n" {names}'],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    return dict(zip(REFERENCE_ENV, out.stdout.splitlines(), strict=True))


def test_env_sh_exports_the_reference_profile():
    clean = {k: v for k, v in os.environ.items() if k not in REFERENCE_ENV}
    assert _sourced(clean) == REFERENCE_ENV


@pytest.mark.parametrize("value", ["", "X86_V3 X86_V4"])
def test_env_sh_keeps_a_value_already_set(value):
    clean = {k: v for k, v in os.environ.items() if k not in REFERENCE_ENV}
    got = _sourced({**clean, "NPY_DISABLE_CPU_FEATURES": value})
    assert got["NPY_DISABLE_CPU_FEATURES"] == value
    assert got["OPENBLAS_CORETYPE"] == REFERENCE_ENV["OPENBLAS_CORETYPE"]
