"""The array operations beside the standard (`emorl.arrays`): random streams that give a
robot the same numbers alone or in any batch, on numpy and on torch alike."""

from __future__ import annotations

import numpy as np
import pytest

from emorl.arrays import NUMPY, Random, bilinear, interp, seed_streams

torch = pytest.importorskip("torch")


def streams(seeds) -> Random:
    return Random([seed_streams(s)["mind"] for s in seeds])


def on_torch(seeds) -> Random:
    import array_api_compat.torch as xp

    return streams(seeds).to(xp, "cpu")


def test_a_robot_draws_the_same_numbers_alone_and_in_a_batch():
    batch, alone = streams([3, 7, 11]), streams([7])
    first = batch.uniform(4)
    np.testing.assert_array_equal(first[1], alone.uniform(4)[0])
    later = batch.uniform(2, np.array([1]))  # only robot 1 draws
    np.testing.assert_array_equal(later[0], alone.uniform(2)[0])
    assert list(batch.drawn) == [4, 6, 4]
    assert not np.array_equal(first[0], first[2])  # streams of other seeds differ
    assert ((first >= 0.0) & (first < 1.0)).all()


def test_torch_streams_draw_numpy_s_numbers_bit_for_bit():
    """On torch the streams are int64 bit patterns (no uint64 arithmetic there): every
    draw is the float64 numpy gives."""
    seeds = [0, 1, 2, 99]
    host, device = streams(seeds), on_torch(seeds)
    rows = np.array([0, 3])
    checks = [
        (host.uniform(5), device.uniform(5)),
        (host.uniform(3, rows), device.uniform(3, torch.as_tensor(rows))),
        (
            host.uniform_each(np.array([2, 0, 4]), np.array([1, 2, 3])),
            device.uniform_each(torch.tensor([2, 0, 4]), torch.tensor([1, 2, 3])),
        ),
        (host.integers(6, 2), device.integers(6, 2)),
        (
            host.integers(np.array([2, 3]), 1, rows),
            device.integers([2, 3], 1, torch.tensor([0, 3])),
        ),
    ]
    for expected, got in checks:
        assert isinstance(got, torch.Tensor)
        np.testing.assert_array_equal(got.numpy(), expected)
    np.testing.assert_array_equal(device.drawn.numpy().view(np.uint64), host.drawn)
    device.to(NUMPY)  # and back: the streams go on where they were
    np.testing.assert_array_equal(device.uniform(2), host.uniform(2))


def test_tables_and_grids_agree_on_torch():
    xs, ys = np.array([0.0, 1.0, 3.0]), np.array([1.0, 0.5, -1.0])
    x = np.array([-1.0, 0.0, 0.25, 1.0, 2.0, 5.0])
    np.testing.assert_allclose(interp(torch.as_tensor(x), xs, ys).numpy(), interp(x, xs, ys))
    grid = x.reshape(2, 3)  # any shape, as numpy's
    np.testing.assert_allclose(interp(torch.as_tensor(grid), xs, ys).numpy(), interp(grid, xs, ys))
    grid = np.random.RandomState(0).uniform(size=(2, 5, 4))
    px, py = np.array([[0.01, 0.33], [0.5, 2.0]]), np.array([[-1.0, 0.2], [0.31, 0.05]])
    expected = bilinear(grid, (0.0, 0.0), 0.1, px, py)
    got = bilinear(torch.as_tensor(grid), (0.0, 0.0), 0.1, torch.as_tensor(px), torch.as_tensor(py))
    assert expected.shape == (2, 2, 2)
    np.testing.assert_allclose(got.numpy(), expected, rtol=0, atol=1e-15)


def test_moving_the_streams_to_numpy_keeps_them_as_they_are():
    r, fresh = streams([1, 2]), streams([1, 2])
    r.uniform(3)
    fresh.uniform(3)
    keys, drawn = r.keys, r.drawn
    assert r.to(NUMPY) is r and r.xp is NUMPY
    assert r.keys is keys and r.drawn is drawn, "the host streams were copied"
    assert r.keys.dtype == np.uint64 and r.drawn.dtype == np.uint64
    np.testing.assert_array_equal(r.uniform(4), fresh.uniform(4))
