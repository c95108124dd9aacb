"""A bird's-eye GIF of one scene of a finished run: ground truth, the detections on disk, the tracks with ids.

Why: a MOTA says *that* a tracker failed, not *why*. Watching the scene from above (a track that dies when a
car is occluded, an id that jumps to a neighbour, a false track that follows clutter) is what a researcher
does next, so :mod:`framework.reports.html` puts one animation beside every run's numbers.

What is drawn comes from files only, never from a rerun: the run's written ``estimates/NNNN.txt`` (the
tracks at or above the run's chosen score threshold, as the evaluation scores them), the scene's KITTI
``label_02`` file (Car ground truth) and, for a detector that replays saved detections (its config has a
``path`` folder that :func:`~framework.kitti.detections.read_detections` reads, as PointRCNN's does), the
saved detections *as on disk*, before the detector plugin's calibration and cutoffs. Other detectors compute
their detections at run time, and the animation says "detections not shown".

Caching: an animation costs seconds, and a report is rebuilt often. The GIF is written next to the run
(``<run>/animation/bev_NNNN_<key>.gif``) under a key that digests every input file, the options and this
module's source, so a cached file is always the one the current inputs and code would draw.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from framework.errors import ConfigError, InputError
from framework.estimates import EstimateTable
from framework.ground_truth import CAR, DONTCARE
from framework.io import atomic_path
from framework.kitti.detections import read_detections
from framework.kitti.labels import read_tracking_labels

#: Bird's-eye extent [m]: x forward from the camera, y to the left (the paper's region is x < 57, |y| < 48).
X_RANGE = (-5.0, 60.0)
Y_RANGE = (-30.0, 30.0)


@dataclass(frozen=True)
class AnimationOptions:
    """Config keys ``report.*`` that shape an animation (``conf/config.yaml``)."""

    scene: int = 0  #: index into the run's scenes (metrics.json["scenes"])
    max_frames: int = 150  #: the first frames of the scene that are drawn (a GIF stays small)
    dpi: int = 72
    fps: int = 10


@dataclass(frozen=True)
class Animation:
    """One run's animation: where it is, what it shows, and what it cost."""

    path: Path
    sequence: int
    frames: tuple[int, int]  #: first and last frame drawn
    caption: str
    seconds: float  #: time to draw it (0 when cached)
    cached: bool


def chosen_scene(metrics: dict, index: int) -> tuple[int, int, int]:
    """``(sequence, first_frame, end_frame)`` of the run's scene ``index`` (end inclusive)."""
    scenes = metrics.get("scenes") or []
    if not -len(scenes) <= index < len(scenes):
        raise ConfigError(f"report.scene={index}: the run has {len(scenes)} scene(s) (choose 0..{len(scenes) - 1})")
    sequence, first, end = scenes[index]
    return int(sequence), int(first), int(end)


def _file_digest(path: Path | None) -> str:
    return "none" if path is None else hashlib.sha256(path.read_bytes()).hexdigest()


def saved_detections(metrics: dict, sequence: int) -> tuple[Path | None, dict | None]:
    """The file and the 3-D detections of ``sequence`` the run's detector replays, or ``(None, None)``.

    A detector with a ``path`` of files that are not 3-D detections (MonoGRNet's camera detector reads
    2-D boxes there) counts as one without saved detections: the animation says so instead of failing.
    """
    folder = (metrics.get("config") or {}).get("detector", {}).get("path")
    path = Path(folder) / f"{sequence:04d}.txt" if folder else None
    if path is None or not path.is_file():
        return None, None
    try:
        return path, read_detections(path.parent, sequence)
    except InputError:
        return None, None


def cache_key(files: list[Path | None], options: AnimationOptions, scene: tuple[int, int, int]) -> str:
    """Digest of every input file, the options, the scene and this module's code (see the module docstring)."""
    import matplotlib

    parts = [_file_digest(p) for p in files]
    parts += [repr(sorted(asdict(options).items())), repr(scene), matplotlib.__version__,
              hashlib.sha256(Path(__file__).read_bytes()).hexdigest()]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def animate_run(run_dir: Path, metrics: dict, options: AnimationOptions | None = None) -> Animation:
    """Draw (or reuse) the bird's-eye GIF of the chosen scene of the run in ``run_dir``.

    Raises
    ------
    InputError
        The run has no estimates file for the scene, or the labels cannot be read.
    """
    options = options or AnimationOptions()
    sequence, first, end = chosen_scene(metrics, options.scene)
    last = min(end, first + options.max_frames - 1)
    estimates = Path(run_dir) / "estimates" / f"{sequence:04d}.txt"
    if not estimates.is_file():
        raise InputError(estimates, "no estimates for the scene chosen by report.scene")
    labels = Path(metrics.get("config", {}).get("dataset_root", "")) / "training" / "label_02" / f"{sequence:04d}.txt"
    detections, saved = saved_detections(metrics, sequence)
    key = cache_key([estimates, labels, detections], options, (sequence, first, last))
    out = Path(run_dir) / "animation" / f"bev_{sequence:04d}_{key[:16]}.gif"
    threshold = float(metrics.get("threshold") or 0.0)
    detector = metrics.get("detector", "?")
    caption = describe(sequence, (first, last), threshold, detector if detections is None else None)
    if out.is_file():
        return Animation(out, sequence, (first, last), caption, 0.0, True)
    start = time.perf_counter()
    table = EstimateTable.read_kitti_text(estimates)
    keep = table.score >= threshold
    truth = read_tracking_labels(labels)
    for old in out.parent.glob(f"bev_{sequence:04d}_*.gif"):
        old.unlink()
    with atomic_path(out) as tmp:
        _draw(tmp, range(first, last + 1), table, keep, truth, saved, options,
              f"{detector} / {metrics.get('tracker')}, sequence {sequence:04d}")
    return Animation(out, sequence, (first, last), caption, time.perf_counter() - start, False)


def describe(sequence: int, frames: tuple[int, int], threshold: float, no_detections_from: str | None) -> str:
    """The caption of an animation: what each colour is, and whether detections are shown."""
    text = (f"Sequence {sequence:04d}, frames {frames[0]}-{frames[1]}, seen from above (the camera at the "
            "triangle, looking up the page). Green: ground-truth cars; grey: other labelled objects (vans, "
            f"cyclists, ...; not scored as cars). Coloured: tracks with score >= {threshold:.3f} (the run's "
            "threshold), labelled with their ids. ")
    if no_detections_from is None:
        return text + "Grey dashed: the saved detections as on disk (before calibration and cutoffs)."
    return text + f"Detections not shown ({no_detections_from} has no saved detections on disk)."


def corners(bev: np.ndarray) -> np.ndarray:
    """``(N, 4, 2)`` corners of BEV boxes in plot coordinates (horizontal = −y, so left is left; vertical = x)."""
    x, y, heading, half_l, half_w = (bev[:, k, None] for k in range(5))
    along = np.array([1.0, 1.0, -1.0, -1.0]) * half_l
    across = np.array([1.0, -1.0, -1.0, 1.0]) * half_w
    cx = x + along * np.cos(heading) - across * np.sin(heading)
    cy = y + along * np.sin(heading) + across * np.cos(heading)
    return np.stack([-cy, cx], axis=-1)


def _draw(path: Path, frames: range, table: EstimateTable, keep: np.ndarray, truth: dict, saved: dict | None,
          options: AnimationOptions, title: str) -> None:
    """Write the GIF frame by frame.

    Why blitting: drawing the axes, ticks and labels is most of a full matplotlib redraw, and they never
    change. They are drawn once; each frame restores them and draws only the boxes and labels (as
    matplotlib's blitting guide does), then the frames go to Pillow, as ``PillowWriter`` would write them.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection
    from PIL import Image

    fig, ax = plt.subplots(figsize=(4.6, 5.0), dpi=options.dpi)
    ax.set_xlim(-Y_RANGE[1], -Y_RANGE[0])
    ax.set_ylim(*X_RANGE)
    ax.set_aspect("equal")
    ax.set_xlabel("← left      lateral [m]      right →")
    ax.set_ylabel("x forward [m]")
    ax.set_title(f"{title}\n", fontsize=8)
    ax.plot([0], [0], marker="^", color="black", markersize=7)
    layers = {
        "dets": PolyCollection([], facecolors="none", edgecolors="0.45", linestyles="--", linewidths=0.8),
        "other": PolyCollection([], facecolors=(0.5, 0.5, 0.5, 0.25), edgecolors="0.5", linewidths=0.8),
        "truth": PolyCollection([], facecolors=(0.1, 0.6, 0.2, 0.25), edgecolors=(0.1, 0.5, 0.1), linewidths=1.2),
        "tracks": PolyCollection([], facecolors="none", linewidths=1.6),
    }
    for layer in layers.values():
        layer.set_animated(True)
        ax.add_collection(layer)
    clock = ax.text(0.5, 1.01, "", transform=ax.transAxes, ha="center", va="bottom", fontsize=8, animated=True)
    tab10 = plt.get_cmap("tab10")
    palette = [tab10(k) for k in (0, 1, 3, 4, 5, 6, 8, 9)]  # no green or grey: those are the ground truth

    def colours(track_id: int) -> tuple:
        return palette[track_id % len(palette)]

    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for frame in frames:
        gt = truth.get(frame)
        category = gt.category if gt is not None else np.zeros(0, np.int8)
        layers["truth"].set_verts(list(corners(gt.boxes.bev[category == CAR])) if len(category) else [])
        other = (category != CAR) & (category != DONTCARE)
        layers["other"].set_verts(list(corners(gt.boxes.bev[other])) if other.any() else [])
        raw = saved.get(frame) if saved else None
        layers["dets"].set_verts(list(corners(raw.boxes.bev)) if raw is not None and len(raw) else [])
        rows = table.rows_of_frame(frame)
        rows = rows[keep[rows]]
        boxes = corners(table.boxes.bev[rows])
        ids = table.track_id[rows]
        layers["tracks"].set_verts(list(boxes))
        layers["tracks"].set_edgecolors([colours(int(i)) for i in ids])
        labels = [ax.text(b[:, 0].mean(), b[:, 1].max() + 0.8, str(int(i)), fontsize=7, ha="center",
                          color=colours(int(i)), clip_on=True, animated=True)
                  for b, i in zip(boxes, ids, strict=True)]
        clock.set_text(f"frame {frame}")
        canvas.restore_region(background)
        for artist in [*layers.values(), *labels, clock]:
            ax.draw_artist(artist)
        width, height = canvas.get_width_height()
        images.append(Image.frombuffer("RGBA", (width, height), bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1))
        for text in labels:
            text.remove()
    plt.close(fig)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / options.fps),
                   loop=0)
