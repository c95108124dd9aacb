"""match_sequence filters a whole table at once; its matches must be exactly match_frame's, frame by frame.

The evaluation's speed rests on this: the image filter runs once per sequence because each of its steps
is row by row, and only the DontCare test (which needs the frame's labels) runs per frame. If a step ever
mixed rows, the bits of every metric would change; this pins the equality on awkward estimates (outside
the wedge, behind the camera, cut by the image border, under a DontCare box, frames without estimates).
"""

from __future__ import annotations

import numpy as np
from evaluation_cases import CALIB, car, ground_truth, table

from framework.evaluation.prepare import EvalParams, empty_ground_truth, image_filter, match_frame, match_sequence
from framework.ground_truth import CAR, DONTCARE


def test_sequence_matches_equal_frame_by_frame_matches() -> None:
    rng = np.random.default_rng(7)
    rows = []
    for frame in range(8):
        if frame == 3:
            continue  # a frame without estimates
        for track in range(12):
            x, y = rng.uniform(-5, 60), rng.uniform(-30, 30)
            rows.append((frame, track, car(x, y, rng.uniform(-np.pi, np.pi)), float(rng.uniform(0.05, 1.0))))
    estimates = table(rows)
    labels = {}
    for frame in range(8):
        boxes = [car(15, 2), car(25, -4), car(40, 6)]
        bbox2d = [[500, 150, 600, 220], [650, 160, 700, 200], [300, 0, 1200, 370]]  # the last: DontCare
        labels[frame] = ground_truth(frame, [1, 2, 3], boxes, categories=[CAR, CAR, DONTCARE] if frame % 2 else None,
                                     bbox2d=bbox2d)
    params = EvalParams()
    frames = np.arange(0, 9)  # frame 8 has neither labels nor estimates
    sequence = match_sequence(labels, estimates, frames, CALIB, params, params.iou_threshold)
    dontcare_dropped = 0
    for frame, got in zip(frames, sequence, strict=True):
        rows_of_frame = np.flatnonzero(estimates.frame == frame)
        gt = labels.get(int(frame)) or empty_ground_truth(int(frame))
        want = match_frame(gt, estimates.boxes.take(rows_of_frame), estimates.track_id[rows_of_frame],
                           estimates.score[rows_of_frame], CALIB, params, params.iou_threshold)
        for field in want.__dataclass_fields__:
            a, b = getattr(got, field), getattr(want, field)
            assert np.array_equal(a, b) and np.asarray(a).dtype == np.asarray(b).dtype, (frame, field)
        if len(rows_of_frame):
            passed_image = image_filter(estimates.boxes.bev[rows_of_frame], CALIB, params)[0]
            dontcare_dropped += int(passed_image.sum()) - len(got.est_track_id)
    assert dontcare_dropped > 0  # the per-frame DontCare test ran and removed estimates
