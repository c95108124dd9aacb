"""``tracker.report_score`` (issue 15): the localisation probability and what each setting reports."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from framework.errors import ConfigError
from framework.kitti.layout import KittiTrackingRoot, default_root
from framework.runner import load_scene, run_scene
from framework.types import Boxes, Detections, FrameInputs, TrackEstimates
from framework.validation import validate_values
from plugins.detectors.pointrcnn import PointRCNN, PointRCNNParams
from plugins.trackers.pdfmht.localisation import disc_probability, match_probability
from plugins.trackers.pdfmht.params import PDFMHTParams
from plugins.trackers.pdfmht.tracker import PDFMHT

NOISE = np.diag(np.square([0.4, 0.4, 0.2, 0.5, 0.25]))


def _rotated(heading: float, along: float, across: float) -> np.ndarray:
    """2×2 covariance with standard deviations ``along`` and ``across`` the direction ``heading``."""
    c, s = np.cos(heading), np.sin(heading)
    rot = np.array([[c, -s], [s, c]])
    return rot @ np.diag([along**2, across**2]) @ rot.T


def _monte_carlo(heading: float, cov: np.ndarray, along: float, across: float, n: int = 400_000) -> float:
    e = np.random.default_rng(7).multivariate_normal(np.zeros(2), cov, n)
    c, s = np.cos(heading), np.sin(heading)
    a, b = c * e[:, 0] + s * e[:, 1], -s * e[:, 0] + c * e[:, 1]  # along, across the heading
    return float(np.mean((a / along) ** 2 + (b / across) ** 2 < 1.0))


# ---------------------------------------------------------------------------------------- the probability
def test_the_probability_is_one_without_uncertainty() -> None:
    zero = np.zeros((3, 2, 2))
    assert np.array_equal(match_probability(np.array([0.0, 1.0, -2.5]), zero, 2.04, 0.82), np.ones(3))
    degenerate = _rotated(0.3, 0.5, 0.0)[None]  # certain across, uncertain along: finite, in (0, 1]
    assert 0.99 < match_probability(np.array([0.3]), degenerate, 2.04, 0.82)[0] <= 1.0


def test_the_probability_decreases_with_the_covariance() -> None:
    base = _rotated(0.4, 0.8, 0.3)
    scales = np.array([0.01, 0.1, 0.5, 1.0, 2.0, 5.0, 20.0, 100.0])
    p = match_probability(np.full(len(scales), 0.4), scales[:, None, None] * base, 2.04, 0.82)
    assert np.all(np.diff(p) < 0) and p[0] > 0.999 and p[-1] < 0.05
    # uncertainty across the heading costs more than the same uncertainty along it (the region is narrow)
    along, across = (match_probability(np.array([0.0]), _rotated(0.0, *s)[None], 2.04, 0.82)[0]
                     for s in ((1.0, 0.1), (0.1, 1.0)))
    assert across < along


def test_an_isotropic_gaussian_in_a_circle_is_the_rayleigh_cdf() -> None:
    sigma = np.array([0.1, 0.5, 1.0, 3.0])
    p = match_probability(np.zeros(4), sigma[:, None, None] ** 2 * np.eye(2), 1.5, 1.5)
    np.testing.assert_allclose(p, 1 - np.exp(-(1.5**2) / (2 * sigma**2)), atol=1e-12)


@pytest.mark.parametrize(("heading", "std_along", "std_across"), [
    (0.0, 1.0, 1.0), (0.0, 2.0, 0.3), (0.7, 0.3, 2.0), (-2.0, 1.5, 0.6), (1.2, 4.0, 4.0), (0.3, 0.05, 3.0)])
def test_the_probability_matches_monte_carlo(heading: float, std_along: float, std_across: float) -> None:
    cov = _rotated(heading + 0.4, std_along, std_across)  # covariance axes off the box heading
    got = match_probability(np.array([heading]), cov[None], 2.04, 0.82)[0]
    assert got == pytest.approx(_monte_carlo(heading, cov, 2.04, 0.82), abs=0.01)


def test_the_quadrature_is_converged_for_extreme_aspect_ratios() -> None:
    # eigenvalues λ₁ = 1, λ₂ = 1e-6 of the scaled covariance: P(λ₁ z₁² + λ₂ z₂² < 1) ≈ P(|z₁| < 1)
    assert disc_probability(np.diag([1.0, 1e-6])[None])[0] == pytest.approx(0.682689, abs=2e-4)


def test_the_probability_is_vectorised_and_symmetric_in_heading() -> None:
    rng = np.random.default_rng(3)
    heading = rng.uniform(-np.pi, np.pi, 50)
    covs = np.stack([_rotated(rng.uniform(-3, 3), *rng.uniform(0.1, 2.0, 2)) for _ in range(50)])
    p = match_probability(heading, covs, 2.04, 0.82)
    assert p.shape == (50,) and np.all((p > 0) & (p <= 1))
    np.testing.assert_allclose(match_probability(heading + np.pi, covs, 2.04, 0.82), p, atol=1e-12)  # a flip


# ---------------------------------------------------------------------------------------- the key
def test_report_score_is_declared_with_its_choices() -> None:
    fields = {f.name: f for f in dataclasses.fields(PDFMHTParams)}
    # localised is the default since it won on scenes 10-20 in every row (issue 15); existence is the authors'
    assert fields["report_score"].default == "localised"
    validate_values(PDFMHTParams, {"report_score": "localised"}, "tracker")
    with pytest.raises(ConfigError, match="report_score"):
        validate_values(PDFMHTParams, {"report_score": "range"}, "tracker")
    with pytest.raises(ConfigError, match="report_match_along"):
        validate_values(PDFMHTParams, {"report_match_along": 0.0}, "tracker")
    tracker = PDFMHT(PDFMHTParams(report_score="range"))  # built without the config layer: refused at the report
    with pytest.raises(ConfigError, match="report_score"):
        tracker.step(FrameInputs(0, np.eye(4), np.zeros((0, 4, 4))), [])


# ---------------------------------------------------------------------------------------- the tracker
class _BeforeReport(PDFMHT):
    """The tracker with the report as it was before ``report_score`` (existence·genuity, issue 15)."""

    def report(self, inputs: FrameInputs) -> TrackEstimates:
        p, s = self.params, self.slots
        reported = self.association.reported(p.report_cutoff)
        unlabelled = reported[s.label[reported] == 0]
        s.label[unlabelled] = np.arange(s.next_label, s.next_label + len(unlabelled))
        s.next_label += len(unlabelled)
        predicted = {}
        if inputs.horizon > 0 and len(inputs.future_ego) >= inputs.horizon:
            predicted[inputs.horizon] = self.predict_ahead(reported, inputs.future_ego[: inputs.horizon])
        return TrackEstimates(inputs.frame, s.label[reported], Boxes(s.mean[reported, :5]),
                              s.reported_score[reported], predicted)


def _same(a: list[TrackEstimates], b: list[TrackEstimates], scores: bool = True) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.frame == y.frame
        assert np.array_equal(x.track_id, y.track_id)
        assert np.array_equal(x.boxes.bev, y.boxes.bev)
        assert x.predicted.keys() == y.predicted.keys()
        for k in x.predicted:
            assert np.array_equal(x.predicted[k].bev, y.predicted[k].bev)
        if scores:
            assert np.array_equal(x.score, y.score)


def _real_scene(tracker: PDFMHT, frames: int = 150) -> list[TrackEstimates]:
    """PointRCNN on the first ``frames`` frames of KITTI tracking scene 0."""
    root = default_root()
    scene = load_scene(KittiTrackingRoot(root), 0, 0, frames, 0)
    detector = PointRCNN(PointRCNNParams(path=str(root / "detections" / "pointrcnn")))
    return run_scene(detector, tracker, scene.info, 0, frames, 10)[0]


def test_existence_reports_bit_identical_estimates_to_before_on_a_real_scene() -> None:
    before = _real_scene(_BeforeReport(PDFMHTParams()))
    assert sum(len(e) for e in before) > 100
    _same(_real_scene(PDFMHT(PDFMHTParams(report_score="existence"))), before)


def test_localised_changes_only_the_score_and_never_raises_it() -> None:
    existence = _real_scene(PDFMHT(PDFMHTParams(report_score="existence")))
    localised = _real_scene(PDFMHT(PDFMHTParams(report_score="localised")))
    _same(localised, existence, scores=False)
    _same(_real_scene(PDFMHT(PDFMHTParams())), localised)  # the default
    ratio = np.concatenate([lo.score / ex.score for lo, ex in zip(localised, existence, strict=True)])
    assert np.all((ratio > 0) & (ratio <= 1)) and ratio.min() < 0.9  # some estimates are poorly localised


def _synthetic(tracker: PDFMHT, n: int = 20) -> list[TrackEstimates]:
    rng = np.random.default_rng(5)
    tracker.start_sequence(None)
    out = []
    for k in range(n):
        bev = np.array([[15.0 + 0.8 * k, 2.0, 0.0, 2.0, 0.9], [35.0, -5.0, 0.0, 2.0, 0.9],
                        [rng.uniform(8, 40), rng.uniform(-8, 8), 0.0, 2.0, 0.9]])
        noise = np.stack([NOISE, NOISE * 25.0, NOISE])  # the second car is measured 5× less precisely
        det = Detections(k, Boxes(bev), np.zeros(3), np.full(3, 0.8), noise, "test")
        out.append(tracker.step(FrameInputs(k, np.eye(4), np.tile(np.eye(4), (10, 1, 1)), horizon=10), [det]))
    return out


def test_the_mht_report_is_localised_too() -> None:
    existence = _synthetic(PDFMHT(PDFMHTParams(hypotheses=3, report_score="existence")))
    localised = _synthetic(PDFMHT(PDFMHTParams(hypotheses=3, report_score="localised")))
    _same(localised, existence, scores=False)
    _same(_synthetic(_BeforeReport(PDFMHTParams(hypotheses=3))), existence)
    last_e, last_l = existence[-1], localised[-1]
    imprecise = np.argmin(np.abs(last_l.boxes.bev[:, 0] - 35.0))
    precise = np.argmin(np.abs(last_l.boxes.bev[:, 0] - (15.0 + 0.8 * 19)))
    ratio = last_l.score / last_e.score
    assert ratio[imprecise] < ratio[precise] <= 1.0


def test_the_fused_tracker_reports_through_the_same_score() -> None:
    def frames(tracker: PDFMHT) -> list[TrackEstimates]:
        tracker.start_sequence(None)
        out = []
        cov = np.diag([4.0, 0.09, 1.0, 0.09, 0.04])  # a camera: poor in range
        laser_cov = np.diag([0.04, 0.04, 0.05, 0.09, 0.04])
        for k in range(15):
            box = np.array([[16.0 + 0.5 * k, 2.0, 0.0, 2.0, 0.85]])
            cam = Detections(k, Boxes(box), np.array([0.9]), np.array([0.9]), cov[None], "camera")
            laser = Detections(k, Boxes(box), np.array([0.5]), np.array([0.5]), laser_cov[None], "laser16",
                               {"fragment": np.zeros(1, bool)})
            out.append(tracker.step(FrameInputs(k, np.eye(4), np.zeros((0, 4, 4))), [cam, laser]))
        return out

    existence = frames(PDFMHT(PDFMHTParams(report_score="existence")))
    localised = frames(PDFMHT(PDFMHTParams(report_score="localised")))
    _same(localised, existence, scores=False)
    assert len(existence[-1]) == 1 and 0 < localised[-1].score[0] < existence[-1].score[0]
