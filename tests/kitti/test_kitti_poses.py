"""Ego poses: the embedded poses files, the devkit OXTS conversion, source selection, bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from framework.errors import InputError
from framework.kitti.layout import default_root
from framework.kitti.poses import EARTH_RADIUS, ego_poses_path, load_ego_poses, read_oxts, read_poses

POSES = default_root() / "training" / "poses"
FRAME_COUNTS = [154, 447, 233, 144, 314, 297, 270, 800, 390, 803, 294, 373, 78, 340, 106, 376, 209, 145, 339,
                1059, 837]
LAT0, LON0, ALT0 = 49.011212804408, 8.4228850417969, 112.83492279053  # a Karlsruhe-like start


def _rx(a: float) -> np.ndarray:
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a: float) -> np.ndarray:
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _rz(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def _pose(roll: float, pitch: float, yaw: float, t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = _rz(yaw) @ _ry(pitch) @ _rx(roll)
    out[:3, 3] = t
    return out


def _oxts_line(lat: float, lon: float, alt: float, roll: float, pitch: float, yaw: float) -> str:
    """A 30-column OXTS line; velocities etc. are filler, the last five are the integer status fields."""
    filler = [0.1 * k for k in range(19)]
    return " ".join([*(repr(float(v)) for v in (lat, lon, alt, roll, pitch, yaw, *filler)), "4", "10", "4", "4", "6"])


def _invert_devkit(pose: np.ndarray, scale: float) -> tuple[float, ...]:
    """OXTS (lat, lon, alt, roll, pitch, yaw) of an absolute devkit pose (inverse of the Mercator/RPY formula)."""
    rot, t = pose[:3, :3], pose[:3, 3]
    yaw = np.arctan2(rot[1, 0], rot[0, 0])
    pitch = np.arctan2(-rot[2, 0], np.hypot(rot[2, 1], rot[2, 2]))
    roll = np.arctan2(rot[2, 1], rot[2, 2])
    lon = t[0] * 180.0 / (scale * np.pi * EARTH_RADIUS)
    lat = np.arctan(np.exp(t[1] / (scale * EARTH_RADIUS))) * 360.0 / np.pi - 90.0
    return lat, lon, t[2], roll, pitch, yaw


def _drive() -> np.ndarray:
    """Frame-0-relative poses: 40 m straight, a 90° left turn of radius 15 m, 20 m straight; gentle pitch/roll."""
    poses, yaw, position = [], 0.0, np.zeros(3)
    steps = [(1.0, 0.0)] * 40 + [(15 * (np.pi / 2) / 30, (np.pi / 2) / 30)] * 30 + [(1.0, 0.0)] * 20
    for i, (step, turn) in enumerate([(0.0, 0.0), *steps]):
        position = position + step * np.array([np.cos(yaw + turn / 2), np.sin(yaw + turn / 2), 0.0])
        yaw += turn
        position[2] = 0.02 * i
        poses.append(_pose(0.005 * np.sin(i / 5), 0.01 * np.sin(i / 7), yaw, position))
    return np.array(poses)


def _write_oxts(path: Path, relative: np.ndarray, start_angles: tuple[float, float, float]) -> None:
    scale = np.cos(LAT0 * np.pi / 180)
    t0 = np.array([scale * LON0 * np.pi * EARTH_RADIUS / 180,
                   scale * EARTH_RADIUS * np.log(np.tan((90 + LAT0) * np.pi / 360)), ALT0])
    start = _pose(*start_angles, t0)
    lines = [_oxts_line(*_invert_devkit(start @ q, scale)) for q in relative]
    path.write_text("\n".join(lines) + "\n")


def test_poses_embedded_files_are_rigid_and_start_at_identity() -> None:
    for sequence, count in enumerate(FRAME_COUNTS):
        poses = read_poses(POSES / f"{sequence:04d}.txt")
        assert poses.shape == (count, 4, 4)
        rot = poses[:, :3, :3]
        np.testing.assert_allclose(np.swapaxes(rot, 1, 2) @ rot, np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)
        np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)
        np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0.0, 0, 0, 1], (count, 4)))
        np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-8)
        assert np.all(poses[:, 2, 2] > 0.995)  # PROVENANCE sanity check: the car stays upright


def test_poses_sequence0_travel_matches_provenance() -> None:
    t = read_poses(POSES / "0000.txt")[:, :3, 3]
    assert np.linalg.norm(t[-1] - t[0]) == pytest.approx(62.2, abs=0.1)


def test_oxts_round_trip_straight_drive_with_turn(tmp_path: Path) -> None:
    relative = _drive()
    path = tmp_path / "0000.txt"
    _write_oxts(path, relative, (0.01, -0.02, 1.2))
    poses = read_oxts(path)
    assert poses.shape == relative.shape
    np.testing.assert_allclose(poses[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(poses[:, :3, :3], relative[:, :3, :3], atol=1e-9)
    np.testing.assert_allclose(poses[:, :3, 3], relative[:, :3, 3], atol=1e-6)
    # The turn really happened: last heading is +90° and the car ended about 15 m + 20 m to the left.
    assert np.arctan2(poses[-1, 1, 0], poses[-1, 0, 0]) == pytest.approx(np.pi / 2, abs=1e-9)
    assert poses[-1, 1, 3] == pytest.approx(35.0, abs=0.05)


def test_oxts_devkit_mercator_and_rotation_order(tmp_path: Path) -> None:
    # Frame 0 level and pointing east; frame 1 is 1e-5° further east, 2 m higher, with distinct angles.
    roll, pitch, yaw = 0.1, -0.2, 0.3
    path = tmp_path / "0001.txt"
    lines = [_oxts_line(LAT0, LON0, ALT0, 0, 0, 0), _oxts_line(LAT0, LON0 + 1e-5, ALT0 + 2, roll, pitch, yaw)]
    path.write_text("\n".join(lines) + "\n")
    poses = read_oxts(path)
    east = np.cos(LAT0 * np.pi / 180) * 1e-5 * np.pi * EARTH_RADIUS / 180
    assert east == pytest.approx(0.73016, abs=1e-5)
    np.testing.assert_allclose(poses[1, :3, 3], [east, 0.0, 2.0], atol=1e-8)
    np.testing.assert_allclose(poses[1, :3, :3], _rz(yaw) @ _ry(pitch) @ _rx(roll), atol=1e-12)


def test_oxts_scale_uses_first_latitude(tmp_path: Path) -> None:
    # Moving north changes the Mercator scale's latitude, but the devkit keeps the first frame's.
    path = tmp_path / "0002.txt"
    path.write_text("\n".join([_oxts_line(LAT0, LON0, ALT0, 0, 0, 0), _oxts_line(LAT0 + 0.01, LON0, ALT0, 0, 0, 0)]))
    scale = np.cos(LAT0 * np.pi / 180)
    north = scale * EARTH_RADIUS * (np.log(np.tan((90 + LAT0 + 0.01) * np.pi / 360))
                                    - np.log(np.tan((90 + LAT0) * np.pi / 360)))
    np.testing.assert_allclose(read_oxts(path)[1, :3, 3], [0.0, north, 0.0], atol=1e-7)


def _tree(tmp_path: Path) -> Path:
    (tmp_path / "training" / "poses").mkdir(parents=True)
    shutil.copy(POSES / "0003.txt", tmp_path / "training" / "poses" / "0003.txt")
    return tmp_path


def test_ego_poses_fall_back_to_poses_file(tmp_path: Path) -> None:
    root = _tree(tmp_path)
    assert ego_poses_path(root, 3) == root / "training" / "poses" / "0003.txt"
    np.testing.assert_array_equal(load_ego_poses(root, 3), read_poses(POSES / "0003.txt"))


def test_ego_poses_prefer_raw_oxts(tmp_path: Path) -> None:
    root = _tree(tmp_path)
    (root / "training" / "oxts").mkdir()
    _write_oxts(root / "training" / "oxts" / "0003.txt", _drive(), (0.0, 0.0, 0.5))
    poses = load_ego_poses(root, 3)
    assert ego_poses_path(root, 3) == root / "training" / "oxts" / "0003.txt"
    assert poses.shape == (91, 4, 4)
    np.testing.assert_allclose(poses[:, :3, 3], _drive()[:, :3, 3], atol=1e-6)


def test_ego_poses_missing_lists_both_paths(tmp_path: Path) -> None:
    with pytest.raises(InputError) as info:
        load_ego_poses(tmp_path, 7)
    message = str(info.value)
    assert "training/oxts/0007.txt" in message and "training/poses/0007.txt" in message
    assert "\n" not in message


POSE_CASES = {
    "truncated line": (lambda line: line[: len(line) // 2], r"expected 12 space-separated numbers"),
    "extra column": (lambda line: line + " 0", r"got 13"),
    "non-number": (lambda line: "x" + line, r"expected a number in column 1"),
    "nan": (lambda line: line.replace("0.3343890717463141", "nan"), r"finite number in column 4"),
    "not rigid": (lambda line: line.replace("0.99986527875809883", "1.5", 1), r"expected a rigid transform"),
}


@pytest.mark.parametrize("case", sorted(POSE_CASES))
def test_poses_malformed_line_names_file_and_line(tmp_path: Path, case: str) -> None:
    path = tmp_path / "0000.txt"
    lines = (POSES / "0000.txt").read_text().splitlines()
    edit, message = POSE_CASES[case]
    lines[1] = edit(lines[1])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=message) as info:
        read_poses(path)
    assert f"{path}:2:" in str(info.value)


OXTS_CASES = {
    "truncated line": (lambda line: line[: len(line) // 2], r"expected 30 space-separated OXTS numbers"),
    "extra column": (lambda line: line + " 0", r"got 31"),
    "non-number": (lambda line: line.replace("4 10", "4 ten"), r"column 27 \(numsats\), got 'ten'"),
    "nan": (lambda line: "nan" + line[line.index(" "):], r"finite number in column 1 \(lat\)"),
    "bad latitude": (lambda line: "91.0" + line[line.index(" "):], r"latitude in \(-90, 90\)"),
}


@pytest.mark.parametrize("case", sorted(OXTS_CASES))
def test_oxts_malformed_line_names_file_and_line(tmp_path: Path, case: str) -> None:
    path = tmp_path / "0000.txt"
    _write_oxts(path, _drive()[:5], (0.0, 0.0, 0.0))
    lines = path.read_text().splitlines()
    edit, message = OXTS_CASES[case]
    lines[3] = edit(lines[3])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=message) as info:
        read_oxts(path)
    assert f"{path}:4:" in str(info.value)


@pytest.mark.parametrize("reader", [read_poses, read_oxts])
def test_poses_empty_and_missing_files_raise(tmp_path: Path, reader) -> None:
    empty = tmp_path / "0005.txt"
    empty.write_text("")
    with pytest.raises(InputError, match=r"0005\.txt: empty file"):
        reader(empty)
    with pytest.raises(InputError, match=r"0006\.txt: file not found"):
        reader(tmp_path / "0006.txt")
