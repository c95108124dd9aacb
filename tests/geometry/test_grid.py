"""The BEV tile grid shared by detectors, lidar code and trackers (SPEC §1.6)."""

from __future__ import annotations

import numpy as np
import pytest

from framework.errors import ConfigError
from framework.geometry.grid import GridSpec, cached_check_tiles, check_tiles

SPEC = GridSpec()


def test_check_tiles_count_and_shape() -> None:
    check = check_tiles(SPEC)
    assert check.shape == (20, 32)
    assert check.sum() == 266
    i, j = np.nonzero(check)
    assert i.min() >= 2 and i.max() <= 17 and j.min() >= 2 and j.max() <= 29
    np.testing.assert_array_equal(check, check[:, ::-1])  # symmetric about y = 0


def test_tile_of_inside_and_centres() -> None:
    xy = np.array([[-3.0, -48.0], [56.999, 47.999], [57.0, 0.0], [-3.1, 0.0], [0.0, 0.0]])
    idx = SPEC.tile_of(xy)
    assert idx.dtype == np.int64
    np.testing.assert_array_equal(idx, [[0, 0], [19, 31], [20, 16], [-1, 16], [1, 16]])
    np.testing.assert_array_equal(SPEC.inside(idx), [True, True, False, False, True])
    centres = SPEC.tile_centres()
    assert centres.shape == (20, 32, 2)
    np.testing.assert_allclose(centres[0, 0], [-1.5, -46.5])
    np.testing.assert_array_equal(SPEC.tile_of(centres.reshape(-1, 2)).reshape(20, 32, 2)[..., 0],
                                  np.arange(20)[:, None].repeat(32, 1))


def test_bad_grid_spec() -> None:
    with pytest.raises(ConfigError):
        GridSpec(tile=0.0)


def test_cached_check_tiles_is_read_only_and_equal() -> None:
    cached = cached_check_tiles(SPEC)
    np.testing.assert_array_equal(cached, check_tiles(SPEC))
    assert cached is cached_check_tiles(GridSpec()) and not cached.flags.writeable
