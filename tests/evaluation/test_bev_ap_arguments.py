"""Wrong arguments to the BEV AP functions are the caller's bug: a plain ValueError, not a user-input error."""

from __future__ import annotations

import numpy as np
import pytest

from framework.errors import PersistBenchError
from framework.evaluation.bev_ap import bev_average_precision, difficulty_masks, interpolated_ap


def test_inconsistent_lengths_and_shapes_are_value_errors() -> None:
    with pytest.raises(ValueError, match="equal lengths, got 2, 1, 1") as info:
        difficulty_masks([0, 0], [0], [40.0])
    assert not isinstance(info.value, PersistBenchError)  # a traceback on purpose: no file is at fault
    frame = (np.zeros((1, 4)), np.ones((1, 3), bool), np.zeros(1, bool), np.zeros((0, 5)), np.zeros(0))
    with pytest.raises(ValueError, match=r"frame 0 gt_boxes must have shape \(N, 5\)"):
        bev_average_precision([frame])
    with pytest.raises(ValueError, match="n_points must be 40"):
        interpolated_ap(np.zeros(0, bool), np.zeros(0), 3, n_points=7)
