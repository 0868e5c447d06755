"""The numeric-kernel fingerprint: stable on one machine, different where kernels round apart."""

import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from emorl.experiments import kernels


def cpu_flags() -> set[str]:
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.is_file():
        return set()
    for line in cpuinfo.read_text().splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


AVX2_FMA = platform.machine() == "x86_64" and {"avx2", "fma"} <= cpu_flags()
OPENBLAS = "openblas" in kernels.describe()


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
    first = kernels.fingerprint()
    assert len(first) == kernels.FINGERPRINT_CHARS and int(first, 16) >= 0
    assert kernels.fingerprint.__wrapped__() == first  # computed again, not the cached one
    assert fingerprint_with() == first


@pytest.mark.skipif(
    not (AVX2_FMA and OPENBLAS), reason="needs an x86-64 CPU with AVX2 and FMA, numpy on OpenBLAS"
)
def test_the_fingerprint_tells_blas_kernels_with_and_without_fma_apart():
    # OpenBLAS's Haswell kernels use FMA, its Nehalem ones do not: small dots round apart.
    assert fingerprint_with(OPENBLAS_CORETYPE="Haswell") != fingerprint_with(
        OPENBLAS_CORETYPE="Nehalem"
    )


@pytest.mark.skipif(not AVX2_FMA, reason="needs an x86-64 CPU with AVX2 and FMA")
def test_the_fingerprint_tells_torch_cpu_capabilities_apart():
    assert fingerprint_with(ATEN_CPU_CAPABILITY="default") != fingerprint_with(
        ATEN_CPU_CAPABILITY="avx2"
    )


def test_the_description_names_torch_and_numpy_kernels():
    about = kernels.describe()
    assert "torch CPU capability" in about and "numpy BLAS" in about
