"""The numeric profile check: what it reports for each way a process can differ from the reference."""

from __future__ import annotations

from scoop_sim import numeric_profile as npf

REFERENCE = {
    "machine": "x86_64",
    "numpy_simd": npf.REFERENCE_NUMPY_SIMD,
    "openblas_coretype": "Haswell",
    "onednn_max_cpu_isa": "AVX2",
}


def test_the_reference_profile_has_no_deviation_and_no_warning():
    assert npf.deviations(REFERENCE) == []
    assert npf.warning_text(REFERENCE) is None


def test_avx512_loops_name_the_variable_and_its_value():
    (line,) = npf.deviations({**REFERENCE, "numpy_simd": "AVX512_ICL"})
    assert "AVX512_ICL" in line and "NPY_DISABLE_CPU_FEATURES" in line
    assert npf.REFERENCE_ENV["NPY_DISABLE_CPU_FEATURES"] in line


def test_openblas_left_to_pick_by_cpu_is_reported():
    (line,) = npf.deviations({**REFERENCE, "openblas_coretype": "auto"})
    assert "OPENBLAS_CORETYPE=Haswell" in line


def test_onednn_free_to_use_avx512_is_reported():
    (line,) = npf.deviations({**REFERENCE, "onednn_max_cpu_isa": "auto"})
    assert "ONEDNN_MAX_CPU_ISA=AVX2" in line


def test_both_deviations_in_one_warning_and_another_architecture_alone():
    text = npf.warning_text({**REFERENCE, "numpy_simd": "X86_V4", "openblas_coretype": "SkylakeX"})
    assert text is not None and "tools/env.sh" in text and "X86_V4" in text and "SkylakeX" in text
    assert len(npf.deviations({**REFERENCE, "machine": "aarch64", "numpy_simd": "ASIMD"})) == 1


def test_this_process_reports_what_numpy_dispatches_to():
    p = npf.profile()
    assert set(p) == set(REFERENCE)
    assert isinstance(p["numpy_simd"], str) and p["numpy_simd"]
