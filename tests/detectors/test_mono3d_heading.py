"""mono3d heading from the 2-D box (aspect ratio + bearing), its fit, the held-out error, and the oracle mode."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from framework.errors import ConfigError, InputError
from framework.kitti.calib import read_calibration
from framework.kitti.labels import read_tracking_labels
from framework.kitti.layout import default_root
from framework.types import FrameInputs, SequenceInfo
from plugins.detectors.mono3d import calibrate, error_report
from plugins.detectors.mono3d.detector import ORACLE_PROVENANCE, Mono3D, Mono3DParams, aspect_model, prior_std
from plugins.detectors.mono3d.heading import (
    GRID_SIZE,
    estimate_heading,
    heading_grid,
    heading_prior,
    posterior,
    summarise,
    wrap_half,
)
from plugins.detectors.mono3d.matching import match_frame

ROOT = default_root()
CALIB0 = read_calibration(ROOT / "training" / "calib" / "0000.txt")
P = Mono3DParams()
MODEL = aspect_model(P)


def info(sequence: int = 0) -> SequenceInfo:
    return SequenceInfo(sequence, np.arange(5), CALIB0, np.eye(4)[None])


def inputs(frame: int) -> FrameInputs:
    return FrameInputs(frame, np.eye(4), np.zeros((0, 4, 4)), None)


def boxes_with_aspect(aspect: np.ndarray, height_px: float = 40.0) -> np.ndarray:
    """Image boxes (x1, y1, x2, y2) of the given aspect ratios (x2 − x1)/(y2 − y1)."""
    a = np.asarray(aspect, np.float64)
    return np.column_stack([np.full(len(a), 500.0), np.full(len(a), 170.0), 500 + a * height_px,
                            np.full(len(a), 170.0 + height_px)])


def estimate(local_yaw: list[float], bearing: list[float], usable: bool = True, rng: float = 30.0):
    b = np.asarray(local_yaw, np.float64)
    box = boxes_with_aspect(MODEL.predicted(b, np.full(len(b), rng)))
    return estimate_heading(box, np.asarray(bearing, np.float64), np.full(len(b), rng), np.full(len(b), usable),
                            MODEL, P.heading_prior_weight, P.heading_prior_std)


# --- the model -------------------------------------------------------------------------------------

def test_aspect_model_and_prior() -> None:
    r = np.array([10.0, 30.0, 60.0])
    # End-on a car is about square in the image, side-on about 2.5 times as wide; near cars less so.
    np.testing.assert_allclose(MODEL.predicted(np.zeros(3), r), P.aspect_end + P.aspect_end_near / r)
    np.testing.assert_allclose(MODEL.predicted(np.full(3, math.pi / 2), r), P.aspect_side + P.aspect_side_near / r)
    assert 1.0 < MODEL.predicted(np.zeros(1), r[1:2])[0] < 1.2 < 2.4 < MODEL.predicted(np.full(1, 1.5), r[1:2])[0]
    # The box cannot tell front from back nor a mirror image: β, −β, β + π give one aspect.
    b = np.linspace(-3, 3, 13)
    for other in (-b, b + math.pi):
        np.testing.assert_allclose(MODEL.predicted(other, np.full(13, 20.0)), MODEL.predicted(b, np.full(13, 20.0)))
    g = heading_grid()
    assert len(g) == GRID_SIZE and g[0] > -math.pi / 2 and g[-1] < math.pi / 2
    prior = heading_prior(g, P.heading_prior_weight, P.heading_prior_std)
    assert np.sum(prior) * math.pi / GRID_SIZE == pytest.approx(1.0, abs=1e-6)
    assert prior.argmax() in (GRID_SIZE // 2 - 1, GRID_SIZE // 2)
    np.testing.assert_allclose(wrap_half([math.pi, -math.pi / 2, math.pi / 2 + 0.1]),
                               [0, -math.pi / 2, -math.pi / 2 + 0.1], atol=1e-12)


def test_end_on_side_on_mirror_and_cut_boxes() -> None:
    # Ahead (bearing 0): end-on -> heading 0 and a tight std; side-on -> crossing (±π/2 is one heading
    # modulo π), but wide: the box is widest at |β| ≈ 68° (the footprint's diagonal), so a side-on
    # box's aspect also fits |β| ≈ 45°.
    est = estimate([0.0, math.pi / 2], [0.0, 0.0])
    assert abs(est.heading[0]) < 0.02 and est.std[0] < 0.06
    assert abs(wrap_half(est.heading[1] - math.pi / 2)) < 0.1 and 0.3 < est.std[1] < 0.8
    np.testing.assert_allclose(MODEL.predicted(np.array([0.79]), np.array([30.0])),
                               MODEL.predicted(np.array([math.pi / 2]), np.array([30.0])), rtol=0.01)
    # A car off the axis at bearing 0.3 rad, heading along the lane (local yaw −0.3): the mirror heading
    # 0.6 rad fits the box as well, and the prior (cars along the lane) picks 0.
    est = estimate([-0.3], [0.3])
    assert abs(est.heading[0]) < 0.05 and est.std[0] < 0.1
    # Ahead with local yaw ±0.45 (a turning car): two equal modes; the Gaussian spans them, centred
    # between, rather than picking one.
    est = estimate([0.45], [0.0])
    post = posterior(boxes_with_aspect(MODEL.predicted(np.array([0.45]), np.array([30.0]))), np.zeros(1),
                     np.full(1, 30.0), np.ones(1, bool), MODEL, P.heading_prior_weight, P.heading_prior_std)[0]
    g = heading_grid()
    modes = g[np.argsort(post)[-2:]]
    assert abs(modes[0] + modes[1]) < 0.05 and abs(abs(modes[0]) - 0.45) < 0.05
    assert abs(est.heading[0]) < 0.05 and 0.3 < est.std[0] < 0.55
    # A box whose aspect is the image border's: the prior, 0 with the prior's std.
    est = estimate([math.pi / 2], [0.2], usable=False)
    assert est.heading[0] == pytest.approx(0.0, abs=1e-9) and est.std[0] == pytest.approx(prior_std(P), rel=1e-3)
    assert 0.4 < prior_std(P) < 0.5
    # summarise of a posterior concentrated in one bin is that bin, with (almost) no spread.
    one = np.zeros((1, GRID_SIZE))
    one[0, 10] = 1.0
    s = summarise(one)
    assert s.heading[0] == pytest.approx(g[10]) and s.std[0] < 1e-9


def test_detector_heading_keys_are_checked() -> None:
    with pytest.raises(ConfigError, match="heading_method"):
        Mono3D(Mono3DParams(heading_method="width"))
    with pytest.raises(ConfigError, match="oracle"):
        Mono3D(Mono3DParams(oracle="all"))
    with pytest.raises(ConfigError, match="heading_prior_weight"):
        Mono3D(Mono3DParams(heading_prior_weight=1.0))
    with pytest.raises(ConfigError, match="aspect_log_std"):
        Mono3D(Mono3DParams(aspect_log_std=0.0))


# --- the fit (scenes 10-20) and the held-out error (scenes 0-9) -------------------------------------

def test_shipped_heading_constants_are_the_fit() -> None:
    """Refit on scenes 10-20 (about 4 s): the heading prior and aspect model within 0.01 + 1 % of the defaults."""
    fit = calibrate.fit_heading(calibrate.collect(), P.car_height, P.height_centre_offset)
    shipped = dataclasses.asdict(P)
    keys = ("heading_prior_weight", "heading_prior_std", "aspect_side", "aspect_end", "aspect_side_near",
            "aspect_end_near", "aspect_log_std", "aspect_outlier")
    off = {k: (fit[k], shipped[k]) for k in keys if abs(fit[k] - shipped[k]) > 0.01 + 0.01 * abs(fit[k])}
    assert not off, f"heading defaults differ from calibrate.fit_heading(): {off}"
    assert fit["aspect_rows"] > 10_000


@pytest.fixture(scope="module")
def report() -> dict:
    return error_report.error_report(range(10))


def test_heldout_heading_error_is_below_the_constant_heading(report: dict) -> None:
    """Scenes 0-9, never fitted on. Measured (all boxes): mean |error| 0.185 rad (new) vs 0.268 (heading 0),
    within 0.2 rad 76 % vs 73 %; cars off the lane's axis: median |error| 0.56 vs 1.02 rad."""
    assert report["n"] > 12_000 and report["sequences"] == list(range(10))
    every = report["rows"][-1]
    assert every["all"] and every["n"] == report["n"]
    assert every["new_abs_mean"] < 0.8 * every["old_abs_mean"]
    assert every["new_within_0.2"] > every["old_within_0.2"]
    for row in report["rows"][1:5]:  # 10-60 m
        assert row["new_abs_mean"] < 0.85 * row["old_abs_mean"], row
    off = report["off_lane"][-1]
    assert off["n"] > 2000 and off["new_abs_median"] < 0.7 * off["old_abs_median"]
    # The range is the detector's either way: one range error per band.
    assert 1.0 < every["range_sd"] < 3.0 and abs(every["range_median"]) < 1.0


def test_error_report_is_written_by_the_command(report: dict, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    text = error_report.format_error_report(report)
    for band in ("| 0-10 |", "| 10-20 |", "| 20-30 |", "| 30-40 |", "| 40-60 |", "| 60+ |", "| all |"):
        assert text.count(band) == 2, band  # all boxes, and cars off the lane's axis
    out = tmp_path / "errors.md"
    calibrate.main(["--report", str(out)])
    assert out.read_text() == text + "\n"
    assert "| 30-40 |" in capsys.readouterr().out


# --- oracle ----------------------------------------------------------------------------------------

def detect(frame: int = 114, **keys: str):
    detector = Mono3D(Mono3DParams(**keys))
    detector.start_sequence(info(0))
    return detector, detector.detect(inputs(frame))


def test_oracle_uses_ground_truth_only_when_asked(tmp_path: Path) -> None:
    missing = str(tmp_path / "no_labels")
    # oracle=none never reads labels (a missing label folder is fine) and says nothing of ground truth.
    plain, est = detect(label_path=missing)
    assert "ORACLE" not in plain.provenance and plain.is_stand_in
    with pytest.raises(InputError, match=r"detector\.oracle needs the sequence's labels"):
        Mono3D(Mono3DParams(oracle="range", label_path=missing)).start_sequence(info(0))
    gt = read_tracking_labels(ROOT / "training" / "label_02" / "0000.txt")[114]
    match, _ = match_frame(est.extras["bbox2d"], est.score, gt)
    hit = match >= 0
    assert 2 <= hit.sum() < len(hit)  # some boxes match a labelled car, at least one does not
    truth = gt.boxes.bev[match[hit]]
    bearing = np.arctan2(est.boxes.bev[:, 1], est.boxes.bev[:, 0])
    for mode in ("range", "range_heading"):
        oracle, det = detect(oracle=mode)
        assert oracle.provenance.startswith(ORACLE_PROVENANCE) and f"oracle={mode}" in oracle.provenance
        assert oracle.is_stand_in
        np.testing.assert_allclose(det.extras["bbox2d"], est.extras["bbox2d"])
        bev = det.boxes.bev
        # Matched: the label's range on the detector's own bearing; unmatched: the estimate.
        np.testing.assert_allclose(np.hypot(bev[hit, 0], bev[hit, 1]), np.hypot(truth[:, 0], truth[:, 1]))
        np.testing.assert_allclose(np.arctan2(bev[:, 1], bev[:, 0]), bearing, atol=1e-12)
        np.testing.assert_allclose(bev[~hit], est.boxes.bev[~hit])
        # Heading: the label's with range_heading only; noise, sizes, scores always the detector's.
        np.testing.assert_allclose(bev[hit, 2], truth[:, 2] if mode == "range_heading" else est.boxes.bev[hit, 2])
        np.testing.assert_allclose(det.covariance, est.covariance)
        np.testing.assert_allclose(bev[:, 3:], est.boxes.bev[:, 3:])
        np.testing.assert_allclose(det.probability, est.probability)
    assert np.abs(np.hypot(truth[:, 0], truth[:, 1]) - np.hypot(*est.boxes.bev[hit, :2].T)).max() > 0.2
