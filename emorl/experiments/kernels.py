"""Which numeric kernels this machine runs, as a fingerprint a rollout can be tied to.

The same config and seed give the same rollout, bit for bit, on one machine. Across
machines the bytes also depend on kernels that libraries pick at run time for the CPU:
numpy's small `dot`s go to OpenBLAS, whose kernel depends on the CPU family (with and
without FMA they round differently), and torch runs its DEFAULT, AVX2 or AVX512 kernels.
On an x86-64 CPU with AVX2 and FMA, forcing `OPENBLAS_CORETYPE=Nehalem` or
`ATEN_CPU_CAPABILITY=default` changes the pinned rollout's digest (docs/performance.md).

`fingerprint()` runs each kind of operation the simulation does on fixed inputs and hashes
the resulting bits. Two machines with the same fingerprint (and the same library versions)
round alike, so the same seed gives them the same rollout; different fingerprints say why a
rollout's bytes differ before anyone looks for a bug.
"""

from __future__ import annotations

import functools
import hashlib

import numpy as np
import torch

PROBE_SEED = 20_260_101
"""Seed of the probes' fixed inputs (any fixed number: it names the probe set)."""
PROBE_SIZE = 64
"""Inputs per probe: enough that two kernels that round differently differ somewhere."""
FINGERPRINT_CHARS = 16
"""Hex digits of the SHA-256 kept: a name for a kernel set, not a security check."""


def _numpy_probes(rng: np.random.RandomState) -> list[np.ndarray]:
    """numpy as the world and the mind use it: small dots and matmuls, an einsum over a
    column-major array, reductions, interpolation and the transcendental ufuncs."""
    matrix = rng.uniform(-1.0, 1.0, (4, 8))
    vectors = rng.uniform(0.0, 1.0, (PROBE_SIZE, 8))
    weights = rng.uniform(0.0, 1.0, 3)
    rays = rng.uniform(0.0, 1.0, (PROBE_SIZE, 8, 3))
    axes = np.asfortranarray(rng.uniform(-1.0, 1.0, (8, 3)))
    x = rng.uniform(-3.0, 3.0, PROBE_SIZE)
    table = np.sort(rng.uniform(0.0, 1.0, 12))
    frame = rng.uniform(-1.0, 1.0, (3, 3))
    return [
        np.array([matrix.dot(v) for v in vectors]),  # (4, 8) . (8,): BLAS gemv (emotions)
        np.array([v[:4].dot(matrix) for v in vectors]),  # (4,) . (4, 8): hormones
        np.array([v @ w for v, w in zip(vectors, vectors[::-1], strict=True)]),  # dot: seek
        np.array([r @ weights for r in rays]),  # (8, 3) @ (3,): IR rays
        np.array([r @ frame for r in rays]),  # (8, 3) @ (3, 3): gemm, sensor angles
        np.array([np.einsum("sj,lsj->ls", axes, r[None]) for r in rays]),
        np.add.reduce(rays * rays, axis=2),
        np.interp(np.abs(x) / 3.0, table, np.cumsum(table)),
        np.cos(x),
        np.sin(x),
        np.arctan2(x, x[::-1]),
        np.exp(x),
        np.expm1(x),
        np.tanh(x),
        np.sqrt(np.abs(x)),
    ]


def _torch_probes(rng: np.random.RandomState) -> list[np.ndarray]:
    """torch as the learner uses it: float64 linear layers, tanh, their gradients, and
    its seeded uniform draws."""
    dtype = torch.float64

    def tensor(*shape: int) -> torch.Tensor:
        return torch.tensor(rng.uniform(-0.5, 0.5, shape), dtype=dtype, requires_grad=True)

    w1, b1, w2 = tensor(3, 10, 8), tensor(3, 10), tensor(3, 10)  # the stacked networks
    v1, c1, v2, c2 = tensor(10, 8), tensor(10), tensor(10), tensor(1)  # one network
    results = []
    for x in torch.tensor(rng.uniform(0.0, 1.0, (PROBE_SIZE, 8)), dtype=dtype):
        with torch.no_grad():  # values at a decision: one batched pass
            results.append((torch.tanh(w1 @ x + b1) * w2).sum(dim=-1))
        q = torch.dot(torch.tanh(torch.addmv(c1, v1, x)), v2) + c2  # one update's pass
        results.extend(torch.autograd.grad(q, (v1, c1, v2, c2), grad_outputs=q.detach()))
    generator = torch.Generator().manual_seed(PROBE_SEED)
    results.append(torch.rand(PROBE_SIZE, generator=generator, dtype=dtype))
    return [t.detach().numpy() for t in results]


@functools.cache
def fingerprint() -> str:
    """A short hash of the bits this machine's numeric kernels give on fixed inputs.

    Libraries pick their kernels when they load, so a process computes it once."""
    rng = np.random.RandomState(PROBE_SEED)
    digest = hashlib.sha256()
    for result in (*_numpy_probes(rng), *_torch_probes(rng)):
        digest.update(np.ascontiguousarray(result, dtype=np.float64).tobytes())
    return digest.hexdigest()[:FINGERPRINT_CHARS]


def describe() -> str:
    """The kernels in words, beside the fingerprint: torch's CPU capability and numpy's BLAS."""
    blas = getattr(np.__config__, "CONFIG", {}).get("Build Dependencies", {}).get("blas", {})
    name = f"{blas.get('name', 'unknown BLAS')} {blas.get('version', '')}".strip()
    return f"torch CPU capability {torch.backends.cpu.get_cpu_capability()}, numpy BLAS {name}"
