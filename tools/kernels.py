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
    {"OPENBLAS_CORETYPE": "Haswell"},
    {"OPENBLAS_CORETYPE": "Zen"},
    {"OPENBLAS_CORETYPE": "Sandybridge"},
    {"OPENBLAS_CORETYPE": "Nehalem"},
    {"OPENBLAS_CORETYPE": "Prescott"},
    {"ATEN_CPU_CAPABILITY": "default"},
    {"ATEN_CPU_CAPABILITY": "avx2"},
)
"""OpenBLAS kernels with FMA (Haswell, Zen), with AVX but no FMA (Sandybridge), SSE only
(Nehalem, Prescott); torch's portable and AVX2 kernels. A choice the CPU cannot run fails
and is reported as such."""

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
    print(f"{'forced kernels':<32} | {'fingerprint':<16} | rollout SHA-256 (first 16)")
    print(f"{'-' * 32} | {'-' * 16} | {'-' * 26}")
    for choice in CHOICES:
        name = " ".join(f"{k}={v}" for k, v in choice.items()) or "(this machine's own)"
        result = subprocess.run(
            [sys.executable, "-c", PROBE, str(ROOT / "tools")],
            env={**os.environ, **choice},
            capture_output=True,
            text=True,
        )
        if result.returncode != 0:
            print(f"{name:<32} | failed: {result.stderr.strip().splitlines()[-1:]}")
            continue
        fingerprint, digest = result.stdout.split()[-2:]
        print(f"{name:<32} | {fingerprint:<16} | {digest[:16]}")


if __name__ == "__main__":
    main()
