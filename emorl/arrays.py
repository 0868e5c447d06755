"""The array operations the batched rules need beyond the Python array API standard.

The world's rules and the mind are written against the array API standard, so that the same
code runs on numpy arrays (the C physics on the CPU) and on torch tensors (a GPU backend):
`namespace(x)` gives the namespace of an array. The standard has no random numbers, no
interpolation and no grid lookup; this module supplies them, and the helpers that turn the
configs of a batch's trials into per-robot arrays.

Every function here gives a robot a result that depends only on that robot's own inputs,
never on how many robots share the batch or where it sits in it: that is what keeps a
trial's rollout identical, bit for bit, alone and in any batch. Reductions in the rules are
sums over a last, contiguous axis (`xp.sum(a * b, axis=-1)`), never matrix products: BLAS
and einsum pick kernels by shape, so their rounding changes with the batch size.
"""

from __future__ import annotations

import math
import types
from collections.abc import Sequence
from typing import Any, TypeAlias

import numpy as np

Array: TypeAlias = Any
"""A batch's array: a numpy array beside the C physics, a torch tensor on a device backend.
The rules and the mind take either and find its operations with `namespace(x)`; the alias is
`Any` because numpy and torch arrays share no type."""

STREAMS = ("world", "mind", "learner", "body")
"""A trial's random streams, spawned in this order from one `numpy.random.SeedSequence`:
the world's (sensor noise, random poses), the mind's (behaviour selection), the learner's
(initial weights, replay draws) and the body's (domain randomisation). A stream's numbers
depend only on its place in this order, so a stream added at the end changes no other."""

_GOLDEN = np.uint64(0x9E37_79B9_7F4A_7C15)
"""SplitMix64's Weyl increment (2**64 / golden ratio)."""
_MIX1 = np.uint64(0xBF58_476D_1CE4_E5B9)
_MIX2 = np.uint64(0x94D0_49BB_1331_11EB)
_MANTISSA_SHIFT = np.uint64(11)
"""A float64 takes 53 random bits: the top 53 of the 64."""
_UNIT = 2.0**-53


def _clip(x: Any, min: Any = None, max: Any = None) -> Any:  # noqa: A002 - the standard's names
    if min is not None:
        x = np.maximum(x, min)
    return x if max is None else np.minimum(x, max)


SHORT_AXIS = 4
"""Axes up to this length are reduced element by element (n - 1 binary ufunc calls, in
order): numpy's reduction machinery costs several times more on them."""


def _slices(x: Any, axis: int) -> list[Any]:
    axis = axis % x.ndim
    return [x[(slice(None),) * axis + (k,)] for k in range(x.shape[axis])]


def _reduction(ufunc: np.ufunc) -> Any:
    def reduce(x: Any, /, *, axis: Any = None, keepdims: bool = False) -> Any:
        if isinstance(axis, int) and not keepdims and 1 < x.shape[axis] <= SHORT_AXIS:
            parts = _slices(x, axis)
            result = ufunc(parts[0], parts[1])
            for part in parts[2:]:
                result = ufunc(result, part)
            return result
        return ufunc.reduce(x, axis=axis, keepdims=keepdims)

    return reduce


def _any(x: Any, /, *, axis: Any = None, keepdims: bool = False) -> Any:
    if axis is None and not keepdims:
        return np.bool_(np.count_nonzero(x))  # a whole-array test: counting is cheapest
    return _reduction(np.logical_or)(x, axis=axis, keepdims=keepdims)


def _all(x: Any, /, *, axis: Any = None, keepdims: bool = False) -> Any:
    if axis is None and not keepdims:
        return np.bool_(np.count_nonzero(x) == np.size(x))
    return _reduction(np.logical_and)(x, axis=axis, keepdims=keepdims)


def _stack(arrays: Any, /, *, axis: int = 0) -> Any:
    if axis in (-1, 1) and all(a.ndim == 1 for a in arrays):  # columns side by side
        return np.ascontiguousarray(np.array(arrays).T)
    return np.stack(arrays, axis=axis)


def _sum(x: Any, /, *, axis: Any = None, dtype: Any = None, keepdims: bool = False) -> Any:
    if dtype is None and x.dtype == np.bool_:
        dtype = np.int64  # the standard's sum of booleans counts them
    if dtype is None:
        return _reduction(np.add)(x, axis=axis, keepdims=keepdims)
    return np.add.reduce(x, axis=axis, dtype=dtype, keepdims=keepdims)


def _numpy_namespace() -> Any:
    """numpy as an array API namespace, with the reductions and `clip` called as the ufuncs
    they wrap (over short axes element by element, `SHORT_AXIS`), `take`, `reshape`,
    `astype` and `argmax` as array methods, and `stack` of columns as one copy: numpy's
    per-call argument handling costs more than the arithmetic on the small arrays of a
    control step."""
    names = {name: getattr(np, name) for name in dir(np) if not name.startswith("_")}
    names.update(
        sum=_sum,
        max=_reduction(np.maximum),
        min=_reduction(np.minimum),
        any=_any,
        all=_all,
        clip=_clip,
        take=lambda x, indices, /, *, axis=None: x.take(indices, axis=axis),
        reshape=lambda x, shape, /: x.reshape(shape),
        astype=lambda x, dtype, /, *, copy=True: x.astype(dtype, copy=copy),
        argmax=lambda x, /, *, axis=None: x.argmax(axis=axis),
        stack=_stack,
    )
    return types.SimpleNamespace(**names)


NUMPY = _numpy_namespace()
"""The namespace of numpy arrays (`namespace` returns it)."""


def namespace(x: Any) -> Any:
    """The array API namespace of an array: `NUMPY` for numpy arrays (numpy 2 conforms),
    otherwise the one `array_api_compat` gives (torch, or a strict test namespace)."""
    if isinstance(x, np.ndarray | np.generic):
        return NUMPY
    import array_api_compat

    return array_api_compat.array_namespace(x)


def move(obj: Any, xp: Any, device: Any = None) -> None:
    """Every numpy array among `obj`'s attributes, as an array of namespace `xp` on `device`
    (the same values and dtypes): the rules and the mind build their state from configs in
    numpy, then `to(xp, device)` moves it where the batch runs. To `NUMPY`: every array of
    another namespace comes back to the host; an array on another device goes through it."""
    for name, value in list(vars(obj).items()):
        if isinstance(value, np.ndarray):
            if xp is not NUMPY:
                setattr(obj, name, xp.asarray(np.array(value), device=device))
        elif hasattr(value, "__dlpack__"):
            host = to_numpy(value)
            setattr(obj, name, host if xp is NUMPY else xp.asarray(host, device=device))


def to_numpy(x: Any) -> np.ndarray:
    """A numpy copy, on the host, of an array of any namespace and device."""
    if isinstance(x, np.ndarray | np.generic):
        return np.array(x)
    import array_api_compat

    return np.from_dlpack(array_api_compat.to_device(x, "cpu")).copy()


# --------------------------------------------------------------------------- random numbers


def seed_streams(seed: int) -> dict[str, np.random.SeedSequence]:
    """The trial's streams (`STREAMS`), all from `SeedSequence(seed)`."""
    return dict(zip(STREAMS, np.random.SeedSequence(seed).spawn(len(STREAMS)), strict=True))


def _splitmix(z: np.ndarray) -> np.ndarray:
    """SplitMix64's output function (Steele, Lea and Flood 2014): a bijective 64-bit mix."""
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def _signed(value: np.uint64) -> int:
    """A 64-bit constant as the int64 with the same bits (torch has no uint64 arithmetic)."""
    return int(value) - (1 << 64) if int(value) >= 1 << 63 else int(value)


def _shift_right(z: Any, bits: int) -> Any:
    """The logical right shift of int64 bit patterns (an arithmetic shift, then the sign
    bits it copied in cleared)."""
    return (z >> bits) & ((1 << (64 - bits)) - 1)


def _splitmix_signed(z: Any) -> Any:
    """`_splitmix` on int64 arrays holding the same bits: multiplication wraps modulo 2**64
    in two's complement, so every bit of the result is the same."""
    z = (z ^ _shift_right(z, 30)) * _signed(_MIX1)
    z = (z ^ _shift_right(z, 27)) * _signed(_MIX2)
    return z ^ _shift_right(z, 31)


class Random:
    """Counter-based random numbers: one independent stream per robot.

    Number n (n = 1, 2, ...) of a robot's stream is SplitMix64's output for the state
    key + n * increment, which is exactly SplitMix64's sequence started at the robot's key.
    A robot's numbers depend on its key and on how many it has drawn, nothing else, so
    drawing for a whole batch at once, or for a subset (`rows`), gives each robot what it
    would draw alone. Draws are cheap: a dozen array operations for the whole batch, on
    numpy arrays, or (`to`) on another namespace's device, where the same bits are drawn
    in int64 arithmetic.
    """

    def __init__(self, seeds: Sequence[np.random.SeedSequence]):
        self.keys = np.array([s.generate_state(1, np.uint64)[0] for s in seeds], np.uint64)
        self.drawn = np.zeros(len(seeds), dtype=np.uint64)
        """How many numbers each robot has drawn so far."""
        self.xp: Any = NUMPY
        self._steps: dict[int, Any] = {}
        """n -> the increments of draws 1..n, made once per size."""

    def to(self, xp: Any, device: Any = None) -> Random:
        """Draw on another array namespace (torch), on `device`: the same numbers, the
        streams held there as int64 bit patterns."""
        if self.xp is not NUMPY:  # back to the host first
            self.keys = to_numpy(self.keys).view(np.uint64)
            self.drawn = to_numpy(self.drawn).view(np.uint64)
            self.xp, self._steps = NUMPY, {}
        if xp is NUMPY:
            return self
        self.keys = xp.asarray(self.keys.view(np.int64), device=device)
        self.drawn = xp.asarray(self.drawn.view(np.int64), device=device)
        self.xp, self._steps = xp, {}
        return self

    def __len__(self) -> int:
        return len(self.keys)

    def _increments(self, n: int) -> Any:
        if n not in self._steps:
            steps = np.arange(1, n + 1, dtype=np.uint64) * _GOLDEN
            if self.xp is not NUMPY:
                device = self.xp.asarray(self.keys).device
                steps = self.xp.asarray(steps.view(np.int64), device=device)
            self._steps[n] = steps
        return self._steps[n]

    def _unit(self, states: Any) -> Any:
        """Floats in [0, 1) from SplitMix64 states: the top 53 bits of each output."""
        if self.xp is NUMPY:
            return (_splitmix(states) >> _MANTISSA_SHIFT).astype(np.float64) * _UNIT
        bits = _shift_right(_splitmix_signed(states), int(_MANTISSA_SHIFT))
        return self.xp.astype(bits, self.xp.float64) * _UNIT

    def _golden(self) -> Any:
        return _GOLDEN if self.xp is NUMPY else _signed(_GOLDEN)

    def uniform(self, n: int, rows: Any = None) -> Any:
        """(robots, n) float64 in [0, 1): the next n numbers of each robot in `rows` (all
        robots if None; an index array otherwise), advancing only those robots' streams."""
        keys = self.keys if rows is None else self.keys[rows]
        start = self.drawn if rows is None else self.drawn[rows]
        states = (keys + start * self._golden())[:, None] + self._increments(n)
        if rows is None:
            self.drawn += np.uint64(n) if self.xp is NUMPY else n
        else:
            self.drawn[rows] = start + (np.uint64(n) if self.xp is NUMPY else n)
        return self._unit(states)

    def uniform_each(self, counts: Any, rows: Any) -> Any:
        """(robots, max(counts)) float64 in [0, 1): the next counts[k] numbers of robot
        rows[k] in row k (entries past a robot's count are not its numbers: ignore them),
        advancing each robot's stream by its own count only."""
        xp = self.xp
        if xp is NUMPY:
            counts = np.asarray(counts, dtype=np.uint64)
            n = int(counts.max(initial=0))
        else:
            counts = xp.astype(counts, xp.int64)
            n = int(xp.max(counts)) if counts.shape[0] else 0
        keys, start = self.keys[rows], self.drawn[rows]
        states = (keys + start * self._golden())[:, None] + self._increments(n)
        self.drawn[rows] = start + counts
        return self._unit(states)

    def integers(self, high: Any, n: int, rows: Any = None) -> Any:
        """(robots, n) int64 uniform in 0 .. high - 1 (`high` per robot or shared): one
        uniform number each, scaled and floored."""
        xp = self.xp
        u = self.uniform(n, rows)
        if xp is NUMPY:
            high = np.asarray(high, dtype=np.float64)
            return np.minimum(np.floor(u * high.reshape(-1, 1)), high.reshape(-1, 1) - 1).astype(
                np.int64
            )
        high = xp.reshape(xp.asarray(high, dtype=xp.float64, device=u.device), (-1, 1))
        return xp.astype(xp.minimum(xp.floor(u * high), high - 1), xp.int64)


# --------------------------------------------------------------------------- tables and grids


def interp(x: Any, xs: np.ndarray, ys: np.ndarray) -> Any:
    """The piecewise-linear table (xs increasing -> ys) at every element of x, held at the
    end values outside it: `numpy.interp` on numpy arrays, the same function elsewhere."""
    xp = namespace(x)
    if xp is NUMPY:
        return np.interp(x, xs, ys)
    shape, x = x.shape, xp.reshape(x, (-1,))  # the standard's `take` wants 1-D indices
    on = {"dtype": x.dtype, "device": x.device}
    xs_, ys_ = xp.asarray(xs, **on), xp.asarray(ys, **on)
    j = xp.clip(xp.searchsorted(xs_, x, side="right") - 1, 0, xs_.shape[0] - 2)
    x0, x1 = xp.take(xs_, j), xp.take(xs_, j + 1)
    t = xp.clip((x - x0) / (x1 - x0), 0.0, 1.0)
    y0, y1 = xp.take(ys_, j), xp.take(ys_, j + 1)
    return xp.reshape(y0 + t * (y1 - y0), shape)


def bilinear(grid: Any, origin: tuple[float, float], spacing: float, x: Any, y: Any) -> Any:
    """Values of grids (G, nx, ny) at points (x, y) of any shape S: shape (G, *S).

    Grid point (i, j) sits at origin + spacing * (i, j); points outside take the edge's
    value. Each result is the bilinear blend of the four grid points around its point.
    """
    xp = namespace(x)
    n_grids, nx, ny = grid.shape
    u = xp.clip((xp.reshape(x, (-1,)) - origin[0]) / spacing, 0.0, nx - 1.0)
    v = xp.clip((xp.reshape(y, (-1,)) - origin[1]) / spacing, 0.0, ny - 1.0)
    i = xp.clip(xp.astype(u, xp.int64), 0, nx - 2)  # u >= 0: truncation is the floor
    j = xp.clip(xp.astype(v, xp.int64), 0, ny - 2)
    tx, ty = u - xp.astype(i, u.dtype), v - xp.astype(j, v.dtype)
    # The four grid points around each point, (0, 0), (0, 1), (1, 0), (1, 1), in one gather.
    offsets = xp.asarray(((0,), (1,), (ny,), (ny + 1,)), device=x.device)
    corners = xp.reshape(i * ny + j, (1, -1)) + offsets
    flat = xp.reshape(grid, (n_grids, nx * ny))
    gathered = xp.reshape(xp.take(flat, xp.reshape(corners, (-1,)), axis=1), (n_grids, 4, -1))
    v00, v01, v10, v11 = (gathered[:, k] for k in range(4))
    low, high = v00 + tx * (v10 - v00), v01 + tx * (v11 - v01)
    return xp.reshape(low + ty * (high - low), (n_grids, *x.shape))


# --------------------------------------------------------------------------- configs of a batch


def per_robot(configs: Sequence[Any], field: str, dtype: Any = np.float64) -> np.ndarray:
    """(B,) the value of a config field for each robot of a batch."""
    return np.array([getattr(c, field) for c in configs], dtype=dtype)


def shared(configs: Sequence[Any], field: str) -> Any:
    """A config field that sets the shape of the batch's arrays, so every robot must share
    it: its one value, or a one-line error naming the field."""
    values = {_frozen(getattr(c, field)) for c in configs}
    if len(values) != 1:
        raise ValueError(
            f"a batch mixes {len(values)} values of {type(configs[0]).__name__}.{field}, which"
            " sets array shapes; batch only trials that share it"
        )
    return getattr(configs[0], field)


def _frozen(value: Any) -> Any:
    """A hashable stand-in for a config value (lists and tuples of numbers included)."""
    if isinstance(value, list | tuple):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, float) and math.isnan(value):
        return "nan"
    return value
