"""The numeric-kernel fingerprint: stable on one machine, different where kernels round apart."""

import os
import subprocess
import sys

import pytest

from emorl.experiments import kernels

AVX512 = "X86_V4" in kernels.describe()
"""numpy dispatches to its AVX512 kernels here, so the AVX2 ones can be forced instead."""


def fingerprint_with(**env: str) -> str:
    """The fingerprint in a fresh process with these variables set (kernels are picked at load)."""
    code = "from emorl.experiments.kernels import fingerprint; print(fingerprint())"
    result = subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        check=True,
    )
    return result.stdout.strip()


def test_the_fingerprint_is_the_same_on_every_call():
    first = kernels.fingerprint.__wrapped__()
    assert kernels.fingerprint.__wrapped__() == first
    assert kernels.fingerprint() == first
    assert len(first) == kernels.FINGERPRINT_CHARS
    assert fingerprint_with() == first  # and in a fresh process


@pytest.mark.skipif(not AVX512, reason="needs a CPU on which numpy runs its AVX512 kernels")
def test_the_fingerprint_tells_numpy_simd_kernels_apart():
    """numpy's AVX512 and AVX2 transcendental kernels round differently (so does the pinned
    rollout, docs/performance.md): the fingerprint must say so."""
    avx2 = fingerprint_with(NPY_DISABLE_CPU_FEATURES="AVX512_SPR AVX512_ICL X86_V4")
    assert avx2 != kernels.fingerprint()


def test_the_description_names_numpy_simd_and_mujoco():
    import mujoco

    text = kernels.describe()
    assert text.startswith("numpy") and text.endswith(f"mujoco {mujoco.__version__}"), text
    features = pytest.importorskip("numpy._core._multiarray_umath").__cpu_features__
    for level in kernels.SIMD_LEVELS:  # named exactly where numpy dispatches to it
        named = text.split()[2].rstrip(",").split("/")
        assert (level in named) == bool(features.get(level)), (level, text)
