"""How the pinned rollout's bytes depend on the numeric kernels libraries pick for the CPU.

    python tools/kernels.py

Runs the pinned run of tests/test_determinism.py (tools/pin_rollout.py) in a fresh
process under each kernel choice below, forced through the libraries' own variables, and
prints the kernels' fingerprint and the rollout's digest. Rows with the same fingerprint
should give the same digest; the first row is this machine's own choice.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHOICES = (
    {},
    {"NPY_DISABLE_CPU_FEATURES": "AVX512_SPR"},
    {"NPY_DISABLE_CPU_FEATURES": "AVX512_SPR AVX512_ICL"},
    {"NPY_DISABLE_CPU_FEATURES": "AVX512_SPR AVX512_ICL X86_V4"},
    {"NPY_DISABLE_CPU_FEATURES": "AVX512_SPR AVX512_ICL X86_V4 X86_V3"},
    {"OPENBLAS_CORETYPE": "Nehalem"},
)
"""numpy's SIMD kernels at each level down from this CPU's (AVX512 with its newer
extensions, AVX512 (X86_V4), AVX2 (X86_V3), SSE4 (X86_V2)), and, as a control, OpenBLAS
forced to kernels without FMA: the loop makes no BLAS call, so that must change nothing.
Disabling a level the CPU lacks changes nothing either."""

PROBE = """
import sys, tempfile
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from pin_rollout import pinned_rollout_digest
from emorl.experiments import kernels
with tempfile.TemporaryDirectory() as tmp:
    digest = pinned_rollout_digest(Path(tmp) / "run")
print(kernels.fingerprint(), digest)
"""


def main() -> None:
    width = max(len(" ".join(f"{k}={v}" for k, v in c.items())) for c in CHOICES)
    print(f"{'forced kernels':<{width}} | {'fingerprint':<16} | rollout SHA-256 (first 16)")
    print(f"{'-' * width} | {'-' * 16} | {'-' * 26}")
    for choice in CHOICES:
        name = " ".join(f"{k}={v}" for k, v in choice.items()) or "(this machine's own)"
        result = subprocess.run(
            [sys.executable, "-c", PROBE, str(ROOT / "tools")],
            env={**os.environ, **choice},
            capture_output=True,
            text=True,
        )
        if result.returncode != 0:
            print(f"{name:<{width}} | failed: {result.stderr.strip().splitlines()[-1:]}")
            continue
        fingerprint, digest = result.stdout.split()[-2:]
        print(f"{name:<{width}} | {fingerprint:<16} | {digest[:16]}")


if __name__ == "__main__":
    main()
