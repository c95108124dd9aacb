"""KITTI tree layout and scene selection."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from framework.errors import ConfigError, InputError
from framework.kitti.layout import PAPER_SCENES, KittiTrackingRoot, default_root, resolve_scenes

FRAME_COUNTS = {0: 154, 1: 447, 2: 233, 3: 144, 4: 314, 5: 297, 6: 270, 7: 800, 8: 390, 9: 803, 10: 294,
                11: 373, 12: 78, 13: 340, 14: 106, 15: 376, 16: 209, 17: 145, 18: 339, 19: 1059, 20: 837}


@pytest.fixture(scope="module")
def embedded() -> KittiTrackingRoot:
    return KittiTrackingRoot(default_root())


def test_layout_default_root_is_repo_data() -> None:
    root = default_root()
    assert root.parts[-2:] == ("data", "kitti")
    assert (root.parent.parent / "pyproject.toml").is_file()


def test_layout_embedded_sequences_and_frame_counts(embedded: KittiTrackingRoot) -> None:
    assert embedded.sequences() == list(range(21))
    assert {s: embedded.num_frames(s) for s in embedded.sequences()} == FRAME_COUNTS


def test_layout_paths(embedded: KittiTrackingRoot) -> None:
    training = default_root() / "training"
    assert embedded.label_path(4) == training / "label_02" / "0004.txt"
    assert embedded.calib_path(4) == training / "calib" / "0004.txt"
    assert embedded.poses_path(4) == training / "poses" / "0004.txt"
    assert embedded.oxts_path(4) == training / "oxts" / "0004.txt"
    assert embedded.velodyne_path(4, 12) == training / "velodyne" / "0004" / "000012.bin"
    for sequence in embedded.sequences():
        assert embedded.label_path(sequence).is_file() and embedded.calib_path(sequence).is_file()
        assert embedded.poses_path(sequence).is_file()


def test_layout_missing_label_folder_explains_tree(tmp_path: Path) -> None:
    with pytest.raises(InputError) as info:
        KittiTrackingRoot(tmp_path)
    message = str(info.value)
    assert "expected a KITTI tracking tree" in message and "training/label_02" in message
    assert "\n" not in message


def test_scenes_paper(embedded: KittiTrackingRoot) -> None:
    scenes = resolve_scenes("paper", embedded)
    assert scenes == [(0, 0, 153), (1, 181, 447), (2, 0, 233), (3, 0, 144), (4, 0, 314), (5, 0, 296),
                      (6, 0, 270), (7, 0, 799), (8, 0, 390), (9, 0, 802)]
    assert scenes == list(PAPER_SCENES)


def test_scenes_all_uses_full_sequences(embedded: KittiTrackingRoot) -> None:
    assert resolve_scenes("all", embedded) == [(s, 0, n) for s, n in FRAME_COUNTS.items()]


def test_scenes_list_forms(embedded: KittiTrackingRoot) -> None:
    assert resolve_scenes([3, "4:10-20", [5, 0, 296], "12"], default_root()) == [
        (3, 0, 144), (4, 10, 20), (5, 0, 296), (12, 0, 78)]
    assert resolve_scenes(("1:181-447",), embedded) == [(1, 181, 447)]
    assert resolve_scenes(6, embedded) == [(6, 0, 270)]


def test_scenes_accept_omegaconf_lists(embedded: KittiTrackingRoot) -> None:
    omegaconf = pytest.importorskip("omegaconf")
    spec = omegaconf.OmegaConf.create({"scenes": [2, "3:0-10", [4, 5, 6]]}).scenes
    assert resolve_scenes(spec, embedded) == [(2, 0, 233), (3, 0, 10), (4, 5, 6)]


@pytest.mark.parametrize("spec", [
    "papers", [], [True], ["3:5-2"], ["3:0-145"], [[1, 2]], [[1, 2, 3.5]], ["a:1-2"], [None], 3.5,
    [0, "0:3-5"], [99], {"scene": 1},
])
def test_scenes_invalid_spec_raises(embedded: KittiTrackingRoot, spec: object) -> None:
    with pytest.raises((ConfigError, InputError)) as info:
        resolve_scenes(spec, embedded)
    assert "\n" not in str(info.value)
    if isinstance(info.value, ConfigError):  # the spec's own form: the message names the key
        assert str(info.value).startswith("dataset.scenes"), info.value
    else:  # a range the label file refutes: the message names the file
        assert info.value.path is not None and str(info.value).startswith(str(info.value.path))


@pytest.mark.parametrize(("spec", "kind"), [
    ("papers", ConfigError), ([], ConfigError), ([True], ConfigError), (["3:0-145"], InputError),
    ([0, "0:3-5"], ConfigError), ([99], InputError),
])
def test_scenes_errors_name_the_key_or_the_file(embedded: KittiTrackingRoot, spec: object, kind: type) -> None:
    with pytest.raises(kind):
        resolve_scenes(spec, embedded)


def test_scenes_paper_needs_the_sequences(tmp_path: Path) -> None:
    labels = tmp_path / "training" / "label_02"
    labels.mkdir(parents=True)
    shutil.copy(default_root() / "training" / "label_02" / "0000.txt", labels / "0000.txt")
    assert resolve_scenes("all", tmp_path) == [(0, 0, 154)]
    with pytest.raises(InputError, match=r"0001\.txt: scene \[1, 181, 447\]: sequence 0001 has no label file"):
        resolve_scenes("paper", tmp_path)
