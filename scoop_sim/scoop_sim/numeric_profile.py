"""The numeric profile under which simulated outcomes and trained models are the same on every
x86-64 host.

The soil model is numpy and scipy code, and a scoop's outcome is sensitive to the last bit of
its arithmetic (a grain's centre either lies in the swept soil or just outside it; the contact
force either reaches the arm's limit on this step or on the next). Three libraries choose their
arithmetic by the host's CPU when they load:

- numpy dispatches its loops (exp, sin, sums, ...) to the widest SIMD extension the CPU has:
  X86_V3 (AVX2 + FMA) on most hosts, X86_V4 (AVX-512) on newer ones, whose results differ in
  the last bits;
- OpenBLAS (bundled with numpy and scipy) picks its kernels by CPU model (Haswell, SkylakeX,
  Zen, ...);
- torch's oneDNN (the CNN's convolutions) uses AVX-512 kernels where the CPU has them.

Measured on an AVX-512 host (2026-12-24): six scoops on one terrain already differed in the
last bits with and without AVX-512, and 15 of the paper-size test database's 16 terrains got
other digests than on the AVX2 host that recorded them (all but Single Cardboard Sheet); with numpy capped at X86_V3 and
OpenBLAS's Haswell kernels, terrain 1000 reproduced the AVX2 host's digest exactly, and
OpenBLAS's generic (Prescott) kernels changed it again. Training: tools/tables_at_commit.sh
eed1304 (four methods on seeded synthetic databases) printed the AVX2 host's hash
fd78da4e8c7e1934 only with both the numpy cap and oneDNN capped at AVX2; with either alone it
printed another.

``REFERENCE_ENV`` is that profile: tools/env.sh exports it (a variable already set, even to an
empty value, is kept), Ray's workers get it from the driver, and ``deviations`` tells where a
process runs otherwise (scoop_collect and scoop_closed_loop warn and record it). It needs a
host with AVX2 and FMA (X86_V3); other hosts (older x86, aarch64) compute other, equally valid,
outcomes. Rendering (MuJoCo) and the physics' C code do not depend on it.
"""

from __future__ import annotations

import os
import platform

# The environment of the reference profile (read by numpy, OpenBLAS and oneDNN when they load).
REFERENCE_ENV: dict[str, str] = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
}
REFERENCE_NUMPY_SIMD = "X86_V3"  # the widest numpy dispatch target the profile leaves on


def numpy_simd() -> str:
    """The widest SIMD dispatch target numpy's loops use in this process (its baseline, e.g.
    ``X86_V2``, when no dispatch target is on)."""
    from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__, __cpu_features__

    active = [t for t in __cpu_dispatch__ if __cpu_features__.get(t, False)]
    if active:
        return active[-1]
    return __cpu_baseline__[-1] if __cpu_baseline__ else "none"


def profile() -> dict[str, str]:
    """This process's numeric profile: machine, numpy's widest dispatch target, OpenBLAS core,
    oneDNN's ISA cap."""
    return {
        "machine": platform.machine(),
        "numpy_simd": numpy_simd(),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE") or "auto",
        "onednn_max_cpu_isa": os.environ.get("ONEDNN_MAX_CPU_ISA") or "auto",
    }


def deviations(prof: dict[str, str] | None = None) -> list[str]:
    """Sentences naming where ``prof`` (default: this process) differs from the reference
    profile; empty when outcomes match the reference hosts'."""
    p = profile() if prof is None else prof
    out = []
    if p["machine"] not in ("x86_64", "AMD64"):
        out.append(f"this host is {p['machine']}, not x86-64: outcomes differ from the reference hosts'")
        return out
    if p["numpy_simd"] != REFERENCE_NUMPY_SIMD:
        out.append(
            f"numpy's loops use {p['numpy_simd']}, the reference {REFERENCE_NUMPY_SIMD} "
            f"(set NPY_DISABLE_CPU_FEATURES={REFERENCE_ENV['NPY_DISABLE_CPU_FEATURES']!r} before "
            "numpy loads; a host without AVX2 and FMA cannot)"
        )
    if p["openblas_coretype"] != REFERENCE_ENV["OPENBLAS_CORETYPE"]:
        out.append(
            f"OpenBLAS picks its kernels by CPU ({p['openblas_coretype']}), the reference "
            f"OPENBLAS_CORETYPE={REFERENCE_ENV['OPENBLAS_CORETYPE']}"
        )
    if p.get("onednn_max_cpu_isa", "auto") != REFERENCE_ENV["ONEDNN_MAX_CPU_ISA"]:
        out.append(
            f"torch's oneDNN may use any ISA ({p.get('onednn_max_cpu_isa', 'auto')}), the reference "
            f"ONEDNN_MAX_CPU_ISA={REFERENCE_ENV['ONEDNN_MAX_CPU_ISA']}"
        )
    return out


def warning_text(prof: dict[str, str] | None = None) -> str | None:
    """One warning line for a tool that records outcomes, or None under the reference profile."""
    dev = deviations(prof)
    if not dev:
        return None
    return (
        "outcomes may differ in the last bits from the recorded databases and tables (source "
        "tools/env.sh for the reference numeric profile): " + "; ".join(dev)
    )
