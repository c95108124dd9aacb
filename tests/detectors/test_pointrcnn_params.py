"""A pointrcnn setting that cannot work is a ConfigError naming its key."""

from __future__ import annotations

import pytest

from framework.errors import ConfigError
from plugins.detectors.pointrcnn import PointRCNN, PointRCNNParams


@pytest.mark.parametrize("noise_std", [(1.0, 1.0, 1.0, 1.0), (1.0, 1.0, 0.0, 1.0, 1.0)])
def test_a_bad_noise_std_names_the_key(noise_std: tuple[float, ...]) -> None:
    with pytest.raises(ConfigError, match=r"^detector\.noise_std must be 5 positive numbers"):
        PointRCNN(PointRCNNParams(noise_std=noise_std))
