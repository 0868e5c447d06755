"""Which numeric kernels this machine runs, as a fingerprint a rollout can be tied to.

The same config and seed give the same rollout, bit for bit, on one machine. Across machines
the bytes also depend on kernels picked at run time for the CPU. The rules and the mind use
no BLAS (every reduction is a sum over a last axis, `emorl.arrays`), so what remains is
numpy's transcendental functions (`exp`, `tanh`, `sin`, `atan2`, ...), whose SIMD versions
numpy picks for the CPU's features (AVX2, AVX512), and MuJoCo's own arithmetic.

`fingerprint()` runs each kind of operation the simulation does on fixed inputs, and a few
MuJoCo steps of a fixed probe scene (a wheeled body driving into a wall: contacts, friction,
servos, rangefinders, the arena's integrator), and hashes the resulting bits. The probe is
its own MJCF, not the bundled arena, so that editing the robot or the arena changes the
rollout's bytes but not the machine's fingerprint. Two machines with the same
fingerprint (and the same library versions) round alike, so the same seed gives them the
same rollout; different fingerprints say why a rollout's bytes differ before anyone looks
for a bug.
"""

from __future__ import annotations

import functools
import hashlib

import mujoco
import numpy as np

PROBE_SEED = 20_260_101
"""Seed of the probes' fixed inputs (any fixed number: it names the probe set)."""
PROBE_SIZE = 64
"""Inputs per probe: enough that two kernels that round differently differ somewhere."""
PROBE_STEPS = 200
"""MuJoCo steps of the physics probe (contacts, solver, rangefinders)."""
PROBE_XML = """
<mujoco>
  <option timestep="0.002" integrator="implicitfast" impratio="10"/>
  <worldbody>
    <geom type="plane" size="1 1 0.01"/>
    <geom type="box" size="0.01 0.5 0.025" pos="0.065 0 0.025"/>
    <body pos="0 0 0.0075">
      <freejoint/>
      <geom type="cylinder" size="0.0275 0.015" pos="0 0 0.0105" mass="0.058"/>
      <geom type="sphere" size="0.003" pos="0.02 0 -0.0045" condim="1" priority="1"/>
      <geom type="sphere" size="0.003" pos="-0.02 0 -0.0045" condim="1" priority="1"/>
      <site name="ray" pos="0.0245 0 0.007" zaxis="1 0.2 0"/>
      <body name="left" pos="0 0.0265 0">
        <joint name="left" type="hinge" axis="0 1 0" armature="2e-6"/>
        <geom type="cylinder" size="0.0075 0.0005" euler="90 0 0" mass="0.004"/>
      </body>
      <body name="right" pos="0 -0.0265 0">
        <joint name="right" type="hinge" axis="0 1 0" armature="2e-6"/>
        <geom type="cylinder" size="0.0075 0.0005" euler="90 0 0" mass="0.004"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity joint="left" gear="0.9375" kv="2.5e-4" ctrlrange="-10 10"/>
    <velocity joint="right" gear="0.9375" kv="2.5e-4" ctrlrange="-10 10"/>
  </actuator>
  <sensor>
    <rangefinder site="ray" data="dist dir normal"/>
    <touch site="ray"/>
  </sensor>
</mujoco>
"""
"""The physics probe: a two-wheeled body like the Khepera, a floor and a wall it drives into."""
SIMD_LEVELS = ("AVX512_SPR", "AVX512_ICL", "X86_V4", "X86_V3", "X86_V2", "ASIMD", "SVE")
"""numpy's CPU feature groups that pick its SIMD kernels (`NPY_DISABLE_CPU_FEATURES` takes
these names)."""
FINGERPRINT_CHARS = 16
"""Hex digits of the SHA-256 kept: a name for a kernel set, not a security check."""


def _numpy_probes(rng: np.random.RandomState) -> list[np.ndarray]:
    """numpy as the world and the mind use it: elementwise transcendental functions, sums
    over a last axis, interpolation and running sums."""
    x = rng.uniform(-3.0, 3.0, (PROBE_SIZE, 8))
    unit = rng.uniform(-1.0, 1.0, (PROBE_SIZE, 8))
    table = np.sort(rng.uniform(0.0, 1.0, 12))
    return [
        np.cos(x),
        np.sin(x),
        np.atan2(x, x[::-1]),
        np.acos(unit),
        np.exp(x),
        np.expm1(x),
        np.tanh(x),
        np.sqrt(np.abs(x)),
        np.hypot(x, unit),
        np.power(np.abs(unit), x),
        np.add.reduce(x * unit, axis=-1),
        np.interp(np.abs(x) / 3.0, table, np.cumsum(table)),
        np.cumsum(np.exp(x), axis=-1),
    ]


def _mujoco_probe(rng: np.random.RandomState) -> np.ndarray:
    """The probe scene's state and readings after random wheel commands."""
    model = mujoco.MjModel.from_xml_string(PROBE_XML)
    data = mujoco.MjData(model)
    for command in rng.uniform(-10.0, 10.0, (PROBE_STEPS // 10, 2)):
        data.ctrl[:2] = command
        mujoco.mj_step(model, data, 10)
    return np.concatenate([data.qpos, data.qvel, data.sensordata])


@functools.cache
def fingerprint() -> str:
    """A short hash of the bits this machine's numeric kernels give on fixed inputs.

    Libraries pick their kernels when they load, so a process computes it once."""
    rng = np.random.RandomState(PROBE_SEED)
    digest = hashlib.sha256()
    for result in (*_numpy_probes(rng), _mujoco_probe(rng)):
        digest.update(np.ascontiguousarray(result, dtype=np.float64).tobytes())
    return digest.hexdigest()[:FINGERPRINT_CHARS]


def describe() -> str:
    """The kernels in words, beside the fingerprint: the CPU features numpy dispatches to."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # a numpy that does not say
        return f"numpy {np.__version__}, mujoco {mujoco.__version__}"
    simd = [name for name in SIMD_LEVELS if features.get(name)]
    return f"numpy SIMD {'/'.join(simd) or 'baseline'}, mujoco {mujoco.__version__}"
