"""Fuzzing the ego-pose readers: ``training/poses`` (12 numbers a line) and raw OXTS (30 numbers a line)."""

from __future__ import annotations

import numpy as np
from fuzz_support import (
    KITTI,
    TextCase,
    assert_finite,
    check_missing_and_directory,
    edited,
    fuzz_pair,
    real_lines,
    run_text_case,
    text_cases,
)
from hypothesis import strategies as st

from framework.kitti.poses import EARTH_RADIUS, RIGID_TOLERANCE, read_oxts, read_poses

POSES = [real_lines(KITTI / "training" / "poses" / f"{s:04d}.txt") for s in (0, 4, 12)]


def _oxts_lines(sequence: int, lat0: float = 49.011212804408, lon0: float = 8.4228850417969,
                alt0: float = 112.83492279053) -> list[str]:
    """Raw OXTS lines whose devkit poses are the embedded poses of ``sequence``.

    Raw OXTS is not embedded (only the poses derived from it), so the lines are rebuilt by inverting the
    devkit's Mercator/roll-pitch-yaw formula at a Karlsruhe start; the 24 other columns carry values of
    a real OXTS line (velocities, accelerations, accuracies, then the five integer status fields).
    """
    poses = read_poses(KITTI / "training" / "poses" / f"{sequence:04d}.txt")
    scale = np.cos(lat0 * np.pi / 180)
    start = np.eye(4)
    start[:3, 3] = [scale * lon0 * np.pi * EARTH_RADIUS / 180,
                    scale * EARTH_RADIUS * np.log(np.tan((90 + lat0) * np.pi / 360)), alt0]
    rest = ("-7.3104720174331 -7.5017195634094 10.475090185404 -0.021013811376474 -0.10174524010924 "
            "-0.43419735183098 0.043302983919628 9.8154658049598 -0.29540436045279 -0.046004010458591 "
            "9.8120290094716 -0.0011489071011318 -0.0083237245563836 0.0024436279289797 -0.0011449549829018 "
            "-0.0080811770725879 0.002934434221432 0.12313467431537 0.096439137160686 4 10 4 4 0")
    lines = []
    for pose in start @ poses:
        rot, t = pose[:3, :3], pose[:3, 3]
        yaw, roll = np.arctan2(rot[1, 0], rot[0, 0]), np.arctan2(rot[2, 1], rot[2, 2])
        pitch = np.arctan2(-rot[2, 0], np.hypot(rot[2, 1], rot[2, 2]))
        lon = t[0] * 180.0 / (scale * np.pi * EARTH_RADIUS)
        lat = np.arctan(np.exp(t[1] / (scale * EARTH_RADIUS))) * 360.0 / np.pi - 90.0
        lines.append(" ".join(f"{v:.14g}" for v in (lat, lon, t[2], roll, pitch, yaw)) + " " + rest)
    return lines


OXTS = [_oxts_lines(0)[:200]]


def sane_poses(poses: np.ndarray) -> None:
    assert poses.ndim == 3 and poses.shape[1:] == (4, 4) and len(poses) >= 1
    assert_finite(poses)
    np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(poses), 4)))
    rot = poses[:, :3, :3]
    assert np.abs(np.swapaxes(rot, 1, 2) @ rot - np.eye(3)).max() <= RIGID_TOLERANCE
    assert np.abs(np.linalg.det(rot) - 1).max() <= RIGID_TOLERANCE


def sane_oxts(poses: np.ndarray) -> None:
    sane_poses(poses)
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-9)


def pose_cases() -> st.SearchStrategy[TextCase]:
    return st.sampled_from(POSES).flatmap(lambda lines: text_cases(lines, whole_file=False))


def oxts_cases() -> st.SearchStrategy[TextCase]:
    return text_cases(OXTS[0])


def _poses(case: TextCase) -> None:
    run_text_case("poses (training/poses)", read_poses, case, "0042.txt", sane_poses)


def _oxts(case: TextCase) -> None:
    # The first line sets the Mercator scale and the origin: a pose that overflows relative to it is
    # reported on its own line, which is then a mutated one or the (mutated) first line's partner.
    run_text_case("poses (raw OXTS)", read_oxts, case, "0042.txt", sane_oxts, line_rule=False)


def _two_lines(first: str, second: str, dirty: set[int]) -> TextCase:
    return TextCase(f"{first}\n{second}\n".encode(), None, frozenset(dirty), ("regression",))


_OXTS = OXTS[0][1].split()
#: Found by this fuzzing: huge rotation entries leaked NumPy overflow warnings (and inf - inf = NaN would
#: pass the rigidity test); a longitude or altitude of 1e308 gave NaN poses without any error.
POSE_EXAMPLES = [(edited(POSES[0][1], c0="1.7e308"),),
                 (edited(POSES[0][1], c0="1e200", c1="1e200", c4="1e200", c5="-1e200"),)]
OXTS_EXAMPLES = [
    (_two_lines(OXTS[0][0], " ".join([_OXTS[0], "1.7e308", *_OXTS[2:]]), {2}),),
    (_two_lines(" ".join([*OXTS[0][0].split()[:2], "-1e308", *OXTS[0][0].split()[3:]]),
                " ".join([*_OXTS[:2], "1e308", *_OXTS[3:]]), {1, 2}),),
]

test_poses_fuzz_fast, test_poses_fuzz = fuzz_pair(_poses, [pose_cases()], 30, 1000, POSE_EXAMPLES)
test_oxts_fuzz_fast, test_oxts_fuzz = fuzz_pair(_oxts, [oxts_cases()], 25, 800, OXTS_EXAMPLES)


def test_oxts_lines_rebuild_the_embedded_poses() -> None:
    """The rebuilt OXTS lines are faithful (else the fuzzing above would start from wrong lines)."""
    from fuzz_support import scratch_dir

    with scratch_dir() as root:
        (root / "0000.txt").write_text("\n".join(_oxts_lines(0)) + "\n")
        np.testing.assert_allclose(read_oxts(root / "0000.txt"), read_poses(KITTI / "training" / "poses" / "0000.txt"),
                                   atol=1e-6)


def test_pose_readers_missing_file_and_directory() -> None:
    check_missing_and_directory("poses (training/poses)", read_poses, "0042.txt")
    check_missing_and_directory("poses (raw OXTS)", read_oxts, "0042.txt")
