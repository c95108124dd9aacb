"""Heading of a car from its 2-D image box: the box's aspect ratio against the ray angle.

What a 2-D box honestly says about heading. A car at bearing φ with heading h shows the camera its
*local yaw* β = h − φ (KITTI's observation angle α = rotation_y − ray angle is the same quantity:
β = 3π/2 − α). Its image box is about as wide as the footprint's extent across the line of sight,
2(l·|sin β| + w·|cos β|), and as tall as the car, so the aspect ratio a = (x2 − x1)/(y2 − y1)
measures |sin β|: about 1.1 for a car seen from behind or in front, 2.7 seen from the side. The
model, fitted on scenes 10–20 (:func:`plugins.detectors.mono3d.calibrate.fit_heading`), is

    a(β, r) = (side + side_near/r)·|sin β| + (end + end_near/r)·|cos β|,
    log a ~ (1 − ε)·N(log a(β, r), σ_a²) + ε·U(log a ∈ [−1, 2]),

the 1/r terms for perspective on near cars (the box also spans the visible roof and the near
corners), r the detector's reference range, ε the fraction of gross outliers (boxes cut by an
occluding car, merged boxes).

A box leaves two ambiguities, and neither is guessed away:

* **front/back** (β and β + π give the same box): the heading is estimated modulo π and reported
  in [−π/2, π/2). The tracker matches a detection facing the opposite way as a *flipped* match at
  a fixed cost (``tracker.flip_tolerance``, ``tracker.flip_cost`` of pdfmht), and the BEV IoU of the
  evaluation does not see a flip either, so picking "front" from the 2-D box would add nothing it
  could know.
* **mirror** (β and −β give the same box, mirror images about the line of sight): the heading is
  φ + |β| or φ − |β|. The *prior* decides where the road does: a fraction ``heading_prior_weight``
  of the 10–20 cars head along the ego lane (N(0, ``heading_prior_std``²) modulo π), the rest any
  way (uniform). A car off-axis (|φ| large) whose aspect fits an along-lane heading is put along
  the lane; a car ahead whose aspect says |β| ≈ π/4 keeps both modes.

The posterior (prior × likelihood on a grid of :data:`GRID_SIZE` headings modulo π) is reported
as one Gaussian: its circular mean modulo π (the mean of e^{2ih}, halved) and its std about that
mean. A two-mode mirror posterior thus becomes one wide Gaussian between the modes, not a
confident wrong mode, and the tracker (which uses the covariance the detector gives) leans on it
only as much as it deserves. Boxes cut by the image border (their aspect is the border's) get the
prior alone: heading 0 with the prior's std.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Headings of the posterior grid: GRID_SIZE bins of π/GRID_SIZE over [−π/2, π/2) (1° bins).
GRID_SIZE = 180
#: Range of log aspect ratios the outlier density is uniform over (a ∈ [e⁻¹, e²] = [0.37, 7.4]).
LOG_ASPECT_SPAN = (-1.0, 2.0)
#: Nearest reference range [m] the perspective terms are evaluated at (a box nearer is rarely uncut).
MIN_ASPECT_RANGE = 3.0
#: Smallest predicted aspect ratio (keeps the log finite for any fitted coefficients).
MIN_ASPECT = 0.05


def heading_grid(n: int = GRID_SIZE) -> FloatArray:
    """Bin centres of ``n`` headings modulo π over [−π/2, π/2)."""
    return -math.pi / 2 + (np.arange(n) + 0.5) * math.pi / n


def wrap_half(angle: ArrayLike) -> FloatArray:
    """Angle modulo π, in [−π/2, π/2) (a heading with its flip)."""
    return (np.asarray(angle, np.float64) + math.pi / 2) % math.pi - math.pi / 2


@dataclass(frozen=True, slots=True)
class AspectModel:
    """Box aspect ratio as a function of local yaw and range, and its log-normal noise with outliers.

    Attributes are the ``aspect_*`` keys of :class:`~plugins.detectors.mono3d.params.Mono3DParams`
    (module docstring): ``side``, ``end`` [1], ``side_near``, ``end_near`` [m], ``log_std`` [1] and
    ``outlier`` (fraction).
    """

    side: float
    end: float
    side_near: float
    end_near: float
    log_std: float
    outlier: float

    def predicted(self, local_yaw: ArrayLike, rng: ArrayLike) -> FloatArray:
        """Expected aspect ratio (x2 − x1)/(y2 − y1) of a car at local yaw β [rad] and range r [m]."""
        b = np.asarray(local_yaw, np.float64)
        r = np.maximum(np.asarray(rng, np.float64), MIN_ASPECT_RANGE)
        a = (self.side + self.side_near / r) * np.abs(np.sin(b)) + (self.end + self.end_near / r) * np.abs(np.cos(b))
        return np.maximum(a, MIN_ASPECT)

    def likelihood(self, log_aspect: ArrayLike, local_yaw: ArrayLike, rng: ArrayLike) -> FloatArray:
        """Density of the observed log aspect ratio given local yaw and range (broadcast)."""
        z = (np.asarray(log_aspect, np.float64) - np.log(self.predicted(local_yaw, rng))) / self.log_std
        core = np.exp(-0.5 * z * z) / (math.sqrt(2 * math.pi) * self.log_std)
        return (1.0 - self.outlier) * core + self.outlier / (LOG_ASPECT_SPAN[1] - LOG_ASPECT_SPAN[0])


def heading_prior(grid: ArrayLike, weight: float, std: float) -> FloatArray:
    """Prior density of the heading modulo π: ``weight``·N(0, std²) (wrapped) + (1 − weight)·U."""
    h = np.asarray(grid, np.float64)
    aligned = sum(np.exp(-0.5 * ((h + k * math.pi) / std) ** 2) for k in (-1, 0, 1)) / (math.sqrt(2 * math.pi) * std)
    return weight * aligned + (1.0 - weight) / math.pi


@dataclass(frozen=True, slots=True)
class HeadingEstimate:
    """Row-aligned heading estimates: ``heading`` in [−π/2, π/2) [rad] and its ``std`` [rad]."""

    heading: FloatArray
    std: FloatArray


def posterior(bbox2d: ArrayLike, bearing: ArrayLike, rng: ArrayLike, usable: ArrayLike, model: AspectModel,
              prior_weight: float, prior_std: float, grid: FloatArray | None = None) -> FloatArray:
    """``(N, K)`` posterior over the heading grid (rows sum to 1); rows not ``usable`` are the prior."""
    g = heading_grid() if grid is None else grid
    box = np.asarray(bbox2d, np.float64).reshape(-1, 4)
    phi = np.asarray(bearing, np.float64).reshape(-1, 1)
    ok = np.asarray(usable, bool).ravel() & np.isfinite(phi[:, 0]) & np.isfinite(np.asarray(rng, np.float64))
    w, h = box[:, 2] - box[:, 0], box[:, 3] - box[:, 1]
    ok &= (w > 0) & (h > 0)
    log_a = np.log(np.where(ok, w, 1.0) / np.where(ok, h, 1.0))
    r = np.where(ok, np.asarray(rng, np.float64), 1.0)
    lik = model.likelihood(log_a[:, None], g[None, :] - np.where(ok[:, None], phi, 0.0), r[:, None])
    lik[~ok] = 1.0
    post = lik * heading_prior(g, prior_weight, prior_std)[None, :]
    return post / post.sum(axis=1, keepdims=True)


def summarise(post: FloatArray, grid: FloatArray | None = None) -> HeadingEstimate:
    """Circular mean modulo π of each posterior row and the std about it (module docstring)."""
    g = heading_grid(post.shape[1]) if grid is None else grid
    mean = 0.5 * np.angle(post @ np.exp(2j * g))
    spread = wrap_half(g[None, :] - mean[:, None])
    return HeadingEstimate(wrap_half(mean), np.sqrt(np.sum(post * spread**2, axis=1)))


def estimate_heading(bbox2d: ArrayLike, bearing: ArrayLike, rng: ArrayLike, usable: ArrayLike, model: AspectModel,
                     prior_weight: float, prior_std: float) -> HeadingEstimate:
    """Heading (modulo π) and std of image boxes at ``bearing`` [rad] and reference range ``rng`` [m].

    ``usable`` marks the boxes whose aspect ratio is the car's (not cut by the image border);
    the others get the prior's mean (0) and std.
    """
    return summarise(posterior(bbox2d, bearing, rng, usable, model, prior_weight, prior_std))
