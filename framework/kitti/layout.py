"""Where things are in a KITTI tracking tree, and which (sequence, frame range) scenes to run.

Why one place: the embedded data (``data/kitti``) and a user's full KITTI download share the
devkit layout (``training/label_02``, ``training/calib``, ``training/oxts`` or ``training/poses``,
``training/velodyne``), so every reader takes paths from :class:`KittiTrackingRoot` and a run can
switch trees by changing one setting.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from numbers import Integral
from pathlib import Path

import numpy as np

import framework
from framework.errors import ConfigError, InputError, PersistBenchError
from framework.kitti import lidar, poses
from framework.kitti.labels import LABEL_COLUMNS
from framework.kitti.parsing import MAX_FRAME, read_text, split_lines

#: The paper's scenes (PDFMHT run config): (sequence, first frame, end frame exclusive). Scene 1
#: starts at frame 181 because of a gap in that sequence's lidar data.
PAPER_SCENES: tuple[tuple[int, int, int], ...] = (
    (0, 0, 153), (1, 181, 447), (2, 0, 233), (3, 0, 144), (4, 0, 314),
    (5, 0, 296), (6, 0, 270), (7, 0, 799), (8, 0, 390), (9, 0, 802),
)
#: Sequences never evaluated in the paper (10–20): every fitted constant in the project comes from them.
TRAIN_SEQUENCES: tuple[int, ...] = tuple(range(10, 21))

_TREE = ("expected a KITTI tracking tree: <root>/training/label_02/NNNN.txt, <root>/training/calib/NNNN.txt "
         "and <root>/training/oxts/NNNN.txt or <root>/training/poses/NNNN.txt")

_SEQUENCE_FILE = re.compile(r"^(\d{4})\.txt$")
_RANGE = re.compile(r"^\s*(\d+)\s*:\s*(\d+)\s*-\s*(\d+)\s*$")
_INTEGER = re.compile(r"^\s*(\d+)\s*$")


def default_root() -> Path:
    """The KITTI tree embedded in this repository (``<repo>/data/kitti``)."""
    return Path(framework.__file__).resolve().parents[1] / "data" / "kitti"


class KittiTrackingRoot:
    """A KITTI tracking tree rooted at ``root`` (the folder that holds ``training/``).

    Parameters
    ----------
    root
        Tree root; ``root/training/label_02`` must exist.

    Raises
    ------
    InputError
        ``root/training/label_02`` is not a directory (the message says what a tree looks like).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.training = self.root / "training"
        if not (self.training / "label_02").is_dir():
            raise InputError(self.root, f"{_TREE}; {self.training / 'label_02'} not found")
        self._num_frames: dict[int, int] = {}

    def __repr__(self) -> str:
        return f"KittiTrackingRoot({str(self.root)!r})"

    def sequences(self) -> list[int]:
        """Sequence numbers that have a label file, ascending."""
        found = (_SEQUENCE_FILE.match(p.name) for p in (self.training / "label_02").iterdir())
        return sorted(int(m.group(1)) for m in found if m)

    def label_path(self, sequence: int) -> Path:
        """``training/label_02/NNNN.txt``."""
        return self.training / "label_02" / f"{sequence:04d}.txt"

    def calib_path(self, sequence: int) -> Path:
        """``training/calib/NNNN.txt``."""
        return self.training / "calib" / f"{sequence:04d}.txt"

    def oxts_path(self, sequence: int) -> Path:
        """``training/oxts/NNNN.txt`` (raw OXTS; only in a full download)."""
        return poses.oxts_path(self.root, sequence)

    def poses_path(self, sequence: int) -> Path:
        """``training/poses/NNNN.txt`` (derived poses, as embedded)."""
        return poses.poses_path(self.root, sequence)

    def velodyne_path(self, sequence: int, frame: int) -> Path:
        """``training/velodyne/NNNN/NNNNNN.bin`` (only in a full download)."""
        return lidar.velodyne_path(self.root, sequence, frame)

    def num_frames(self, sequence: int) -> int:
        """Frames of ``sequence``: last labelled frame + 1 (what the devkit's seqmap calls the length).

        Only the frame column is parsed (cached), so listing all 21 sequences stays cheap.
        """
        if sequence not in self._num_frames:
            path = self.label_path(sequence)
            lines = split_lines(path, read_text(path), (17, 18), LABEL_COLUMNS, "17 space-separated label columns")
            frame = lines.integers(lines.floats([0])[:, 0], 0, minimum=0, maximum=MAX_FRAME)
            self._num_frames[sequence] = int(np.max(frame)) + 1
        return self._num_frames[sequence]


_SPEC_HELP = ('expected "paper", "all", or a list of sequences (int), "S:A-B" strings (frames A..B-1) '
              "or [S, A, B] lists")


def _parse_item(item: object) -> tuple[int, int | None, int | None]:
    """One scene item → (sequence, first, end) with ``None`` meaning "whole sequence"."""
    if isinstance(item, bool):
        raise ConfigError(f"dataset.scenes: scene {item!r}: {_SPEC_HELP}")
    if isinstance(item, Integral):
        return int(item), None, None
    if isinstance(item, str):
        if m := _INTEGER.match(item):
            return int(m.group(1)), None, None
        if m := _RANGE.match(item):
            return int(m.group(1)), int(m.group(2)), int(m.group(3))
        raise ConfigError(f"dataset.scenes: scene {item!r}: {_SPEC_HELP}")
    if isinstance(item, Sequence) and len(item) == 3 and all(
            isinstance(v, Integral) and not isinstance(v, bool) for v in item):
        s, a, b = (int(v) for v in item)
        return s, a, b
    raise ConfigError(f"dataset.scenes: scene {item!r}: {_SPEC_HELP}")


def _scene_items(spec: object, tree: KittiTrackingRoot) -> list[object]:
    """The items of a scene specification (``"paper"``, ``"train"`` and ``"all"`` expanded), not yet checked.

    Raises
    ------
    ConfigError
        A specification of the wrong form or an empty list (the message names ``dataset.scenes``).
    InputError
        ``train``/``all`` without label files.
    """
    available = set(tree.sequences())
    if isinstance(spec, str) and spec.strip() == "paper":
        return [list(scene) for scene in PAPER_SCENES]
    if isinstance(spec, str) and spec.strip() == "train":
        items: list[object] = [s for s in TRAIN_SEQUENCES if s in available]
        if not items:
            raise InputError(tree.training / "label_02", "expected label files 0010.txt .. 0020.txt for scenes=train")
        return items
    if isinstance(spec, str) and spec.strip() == "all":
        items = sorted(available)
        if not items:
            raise InputError(tree.training / "label_02", "expected at least one NNNN.txt label file")
        return items
    if isinstance(spec, str | Integral):
        return [spec]
    if isinstance(spec, Sequence):
        if not spec:
            raise ConfigError(f"dataset.scenes: empty list; {_SPEC_HELP}")
        return list(spec)
    raise ConfigError(f"dataset.scenes {spec!r}: {_SPEC_HELP}")


def resolve_scenes(spec: object, root: KittiTrackingRoot | str | Path) -> list[tuple[int, int, int]]:
    """Turn a scene specification into ``(sequence, first_frame, end_frame_exclusive)`` triples.

    Parameters
    ----------
    spec
        ``"paper"`` (:data:`PAPER_SCENES`), ``"train"`` (sequences 10–20, :data:`TRAIN_SEQUENCES`: the
        never-evaluated ones every fit in the project uses), ``"all"`` (every labelled sequence, full length), or a
        list (any non-string sequence, e.g. an OmegaConf ``ListConfig``) whose items are ints (a whole
        sequence), ``"S:A-B"`` strings (sequence S, frames A..B-1) or ``[S, A, B]`` lists. A lone int
        or item string is taken as a one-item list.
    root
        The tree the scenes must exist in.

    Raises
    ------
    ConfigError
        An item of the wrong form, an empty list, or two overlapping ranges of one sequence (they
        would count the same ground truth twice); the message names ``dataset.scenes``.
    InputError
        A sequence without labels, or a range outside ``0 .. num_frames`` or empty (the message
        names the label file).
    """
    scenes, problems = check_scenes(spec, root)
    if problems:
        raise problems[0]
    return [(s, a, b) for s, a, b in scenes if b is not None]


def check_scenes(spec: object, root: KittiTrackingRoot | str | Path
                 ) -> tuple[list[tuple[int, int, int | None]], list[PersistBenchError]]:
    """:func:`resolve_scenes` that goes on past a bad item, for ``mode=check``.

    Why: a check must list every problem of the selected scenes in one pass, and it must still know
    which files a scene whose labels are missing would need (its calibration, poses and sweeps).

    Returns
    -------
    tuple
        ``(scenes, problems)``: one ``(sequence, first, end)`` per item whose sequence is known, in
        spec order (an item overlapping an earlier scene is left out: its frames are that scene's;
        ``end`` is None when the range is refused, or when only the label file, unreadable, could
        tell it), and the error (:class:`ConfigError` for the spec, :class:`InputError` for a file)
        of every item that :func:`resolve_scenes` would refuse.
        A specification of the wrong form as a whole is the single problem.
    """
    tree = root if isinstance(root, KittiTrackingRoot) else KittiTrackingRoot(root)
    try:
        items = _scene_items(spec, tree)
    except PersistBenchError as error:
        return [], [error]
    available = set(tree.sequences())
    resolved: list[tuple[int, int, int]] = []
    scenes: list[tuple[int, int, int | None]] = []
    problems: list[PersistBenchError] = []
    for item in items:
        try:
            sequence, first, end = _parse_item(item)
        except ConfigError as error:
            problems.append(error)
            continue
        start = 0 if first is None else first
        try:
            if sequence not in available:
                raise InputError(tree.label_path(sequence),
                                 f"scene {item!r}: sequence {sequence:04d} has no label file")
            n = tree.num_frames(sequence)
        except InputError as error:  # the label file cannot tell: the spec's range is all there is
            problems.append(error)
            scenes.append((sequence, start, end))
            continue
        stop = n if end is None else end
        if not 0 <= start < stop <= n:
            problems.append(InputError(tree.label_path(sequence), f"scene {item!r}: expected frames 0 <= first < end "
                                       f"<= {n} (sequence {sequence:04d} has {n} frames), got {start}-{stop}"))
            scenes.append((sequence, start, None))  # a refused range is no range at all
            continue
        overlap = [(s, a, b) for s, a, b in resolved if s == sequence and start < b and a < stop]
        if overlap:
            s, a, b = overlap[0]
            problems.append(ConfigError(f"dataset.scenes: scene {item!r} overlaps scene {s}:{a}-{b}; each frame "
                                        "may be evaluated once"))
            continue  # its frames are another scene's
        resolved.append((sequence, start, stop))
        scenes.append((sequence, start, stop))
    return scenes, problems
