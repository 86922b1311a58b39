"""Each package runs with only what its package.xml declares built beside it.

colcon installs every package in a prefix of its own (``install/<pkg>``, the isolated layout),
so sourcing the prefixes of a package's declared workspace dependencies (``depend`` /
``exec_depend``, transitively) and of the package itself, over the venv underlay, is what
``colcon build --packages-up-to <pkg>`` in a fresh workspace gives. In that environment, and
outside the source tree, every module of the package must import: a workspace package used
but not declared is then missing and fails here, whatever the ast-based test in
test_package_dependencies.py reads from the code. (The build half holds by colcon itself: in the
isolated layout each package is configured with only its declared dependencies' prefixes on
CMAKE_PREFIX_PATH, so ``make setup`` fails on an undeclared build dependency of tf2_msgs or
scoop_msgs.)
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
# tools/isolated_builds.sh points this at the install space of its package-by-package build
INSTALL = pathlib.Path(os.environ.get("SCOOP_ISOLATION_INSTALL", ROOT / "install"))
WORKSPACE = sorted(p.parent.name for p in ROOT.glob("*/package.xml"))
INTERFACES = {
    "scoop_msgs": ("msg", "srv", "action"),
    "tf2_msgs": ("msg", "srv", "action"),
    "controller_manager_msgs": ("msg", "srv"),
}

IMPORT_ALL = """
import importlib, sys, traceback
failed = []
for name in sys.argv[1:]:
    try:
        importlib.import_module(name)
    except Exception:
        failed.append(name + ": " + traceback.format_exc(limit=1).strip().splitlines()[-1])
print("\\n".join(failed))
sys.exit(1 if failed else 0)
"""


def declared(package: str) -> set[str]:
    """The workspace packages ``package`` declares as run dependencies (not test ones)."""
    root = ET.parse(ROOT / package / "package.xml").getroot()
    names = {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag) if e.text}
    return names & set(WORKSPACE)


def closure(package: str) -> list[str]:
    """``package`` and every workspace package it declares, transitively; dependencies first."""
    order: list[str] = []

    def visit(name: str) -> None:
        if name in order:
            return
        for dep in sorted(declared(name)):
            visit(dep)
        order.append(name)

    visit(package)
    return order


def modules(package: str) -> list[str]:
    """Every importable module of a package's code (its test folders left out)."""
    if package in INTERFACES:
        return [f"{package}.{kind}" for kind in INTERFACES[package] if (ROOT / package / kind).is_dir()]
    base = ROOT / package
    names = []
    for path in sorted((base / package).rglob("*.py")):
        rel = path.relative_to(base).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        if "test" not in parts:
            names.append(".".join(parts))
    return names


def isolated_environment(prefixes: list[str]) -> dict[str, str]:
    """The venv underlay plus only the install prefixes named, nothing from the source tree."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "COLCON_PREFIX_PATH")}
    venv = str(ROOT / ".venv")
    env["AMENT_PREFIX_PATH"] = env["CMAKE_PREFIX_PATH"] = venv
    for key in ("LD_LIBRARY_PATH", "PATH"):
        env[key] = ":".join(
            p
            for p in env.get(key, "").split(":")
            if p and not p.startswith((str(INSTALL), str(ROOT / "install")))
        )
    script = "".join(f'. "{INSTALL}/{p}/share/{p}/package.sh"\n' for p in prefixes)
    out = subprocess.run(
        ["bash", "-c", f"set -e\n{script}env -0"], env=env, capture_output=True, check=True, cwd="/"
    ).stdout
    return dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)


@pytest.mark.parametrize("package", WORKSPACE)
def test_a_package_imports_with_only_its_declared_workspace_dependencies(package, tmp_path):
    if not (INSTALL / package / "share" / package / "package.sh").is_file():
        pytest.fail(f"install/{package} is missing: build the workspace first (make setup)")
    prefixes = closure(package)
    env = isolated_environment(prefixes)
    outside = [p for p in WORKSPACE if p not in prefixes]
    assert not any(f"/install/{p}" in env.get("PYTHONPATH", "") for p in outside), env.get("PYTHONPATH")
    names = modules(package)
    assert names, f"{package} has no module to import"
    result = subprocess.run(
        [sys.executable, "-c", IMPORT_ALL, *names],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, (
        f"{package} (with {', '.join(prefixes[:-1]) or 'no workspace package'}) fails to import:\n"
        f"{result.stdout}{result.stderr[-2000:]}"
    )
