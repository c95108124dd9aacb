"""The fused frame kernels of ``ab3dmot`` (:mod:`plugins.trackers.ab3dmot_frame`) and the tracker's buffers.

Why: the kernels replace per-step NumPy calls; the centre distance must be NumPy's bit for bit, and
growing the state buffers in the middle of a sequence must not change a single track.
"""

from __future__ import annotations

import numpy as np
import pytest

from framework.types import Boxes, Detections, FrameInputs
from plugins.trackers import ab3dmot, ab3dmot_frame
from plugins.trackers.ab3dmot_kernels import box_columns


def rows(rng: np.random.Generator, n: int, width: int) -> np.ndarray:
    """``n`` state or measurement rows of cars scattered over 30 m, so that some overlap."""
    out = np.zeros((n, width))
    out[:, :7] = np.column_stack([rng.uniform(0, 30, (n, 2)), rng.normal(-1.6, 0.2, n), rng.uniform(-4, 4, n),
                                  rng.uniform(3, 5, n), rng.uniform(1.5, 2, n), rng.uniform(1.3, 1.8, n)])
    return out


@pytest.mark.parametrize("seed", range(10))
def test_centre_affinity_is_minus_numpys_norm(seed: int) -> None:
    rng = np.random.default_rng(seed)
    z, x = rows(rng, int(rng.integers(1, 12)), 7), rows(rng, int(rng.integers(1, 12)), 10)
    (det_bev, det_z, _), (trk_bev, trk_z, _) = box_columns(z), box_columns(x)
    centres = [np.column_stack([bev[:, :2], height]) for bev, height in ((det_bev, det_z), (trk_bev, trk_z))]
    distance = np.linalg.norm(centres[0][:, None, :] - centres[1][None, :, :], axis=-1)
    assert np.array_equal(ab3dmot_frame.centre_affinity(det_bev, det_z, trk_bev, trk_z), -distance)


def scene(rng: np.random.Generator, frames: int) -> list[tuple[FrameInputs, list[Detections]]]:
    """Up to 90 slowly moving cars, a few missed or added per frame, ego driving forward."""
    ego = np.eye(4)
    ego[0, 3] = -0.8
    cars = rows(rng, 90, 7)
    out = []
    for k in range(frames):
        seen = cars[rng.random(len(cars)) < 0.9] + rng.normal(0, 0.05, (1, 7))
        bev = np.column_stack([seen[:, 0], seen[:, 1], seen[:, 3], seen[:, 4] / 2, seen[:, 5] / 2])
        boxes = Boxes(bev, seen[:, 2] + seen[:, 6] / 2, seen[:, 6] / 2)
        n = len(seen)
        batch = Detections(k, boxes, rng.normal(2, 3, n), np.full(n, 0.5), np.tile(np.eye(5), (n, 1, 1)), "lidar")
        out.append((FrameInputs(k, ego, np.tile(ego, (10, 1, 1)), horizon=10), [batch]))
        cars[:, 0] += 0.3
    return out


@pytest.mark.parametrize("preset", ["2019", "2022"])
def test_growing_the_buffers_changes_nothing(preset: str, monkeypatch: pytest.MonkeyPatch) -> None:
    frames = scene(np.random.default_rng(1), 8)

    def run() -> list:
        tracker = ab3dmot.persistbench_trackers()[0].build({"preset": preset})
        tracker.start_sequence(None)
        return [tracker.step(inputs, batches) for inputs, batches in frames]

    roomy = run()
    monkeypatch.setattr(ab3dmot, "_START_CAPACITY", 1)   # grows in the first frames, tracks alive
    tight = run()
    assert max(len(e) for e in roomy) > 64
    for a, b in zip(roomy, tight, strict=True):
        assert np.array_equal(a.track_id, b.track_id) and np.array_equal(a.score, b.score)
        assert np.array_equal(a.boxes.bev, b.boxes.bev) and np.array_equal(a.boxes.z, b.boxes.z)
        assert np.array_equal(a.predicted[10].bev, b.predicted[10].bev)
