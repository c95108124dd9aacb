"""Fuzzing the detection readers: AB3DMOT csv per sequence, KITTI-object text per frame (and the folder
layouts around it), RRC 2-D csv, and the MonoGRNet detector that replays per-frame files."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from fuzz_support import (
    FILE_LEVEL,
    KITTI,
    KITTI_OBJECT,
    TextCase,
    assert_finite,
    call,
    check_error,
    check_missing_and_directory,
    edited,
    fuzz_pair,
    real_lines,
    run_text_case,
    scratch_dir,
    text_cases,
)
from hypothesis import strategies as st

from framework.errors import InputError
from framework.kitti.calib import read_calibration
from framework.kitti.detections import (
    AB3DMOT_TYPES,
    RawDetections,
    RawDetections2D,
    read_2d_detections,
    read_detections,
    read_object_frame,
    read_sequence_csv,
)
from framework.kitti.parsing import MAX_FRAME
from framework.types import FrameInputs, SequenceInfo
from plugins.detectors.monogrnet import MonoGRNet, MonoGRNetParams

CSV = [real_lines(KITTI / "detections" / "pointrcnn" / f"{s:04d}.txt")[:400] for s in (0, 5, 12)]
RRC = [real_lines(KITTI / "detections" / "rrc_2d_car" / f"{s:04d}.txt")[:400] for s in (0, 5, 12)]


def _object_line(csv_line: str) -> str:
    """The KITTI-object form of an AB3DMOT csv detection (the same detector output, the other layout)."""
    cells = csv_line.split(",")
    kind, box, score, size_position_rotation, alpha = cells[1], cells[2:6], cells[6], cells[7:14], cells[14]
    return " ".join([AB3DMOT_TYPES[int(kind)], "0.00", "0", alpha, *box, *size_position_rotation, score])


#: Real per-frame lines: PointRCNN detections in object form, and object-benchmark labels with a score
#: (not DontCare: a detector reports objects, and DontCare's sizes are -1).
OBJECT = [_object_line(line) for line in CSV[0][:60]] + [
    f"{line} 0.{k % 9 + 1}" for k, line in enumerate(
        line for p in sorted((KITTI_OBJECT / "training" / "label_2").glob("*.txt")) for line in real_lines(p)
        if not line.startswith("DontCare"))]


def _per_frame(result: dict, record: type) -> None:
    assert isinstance(result, dict) and list(result) == list(range(len(result)))
    assert len(result) <= MAX_FRAME + 1
    for frame, raw in result.items():
        assert isinstance(raw, record) and raw.frame == frame
        assert raw.bbox2d.shape == (len(raw), 4) and raw.score.shape == (len(raw),)
        assert_finite(raw.bbox2d, raw.score)


def sane_sequence(result: dict) -> None:
    assert len(result) >= 1
    _per_frame(result, RawDetections)
    for raw in result.values():
        sane_frame(raw)


def sane_frame(raw: RawDetections) -> None:
    assert raw.boxes.bev.shape == (len(raw), 5) and raw.boxes.has_height
    assert_finite(raw.boxes.bev, raw.boxes.z, raw.boxes.half_height, raw.score, raw.bbox2d)
    assert np.all(raw.boxes.bev[:, 3:5] >= 0) and np.all(raw.boxes.half_height >= 0)


def sane_2d(result: dict, score_range: tuple[float, float] | None = None) -> None:
    assert len(result) >= 1
    _per_frame(result, RawDetections2D)
    for raw in result.values():
        assert np.all(raw.bbox2d[:, 2] >= raw.bbox2d[:, 0]) and np.all(raw.bbox2d[:, 3] >= raw.bbox2d[:, 1])
        if score_range is not None:
            assert np.all((raw.score >= score_range[0]) & (raw.score <= score_range[1]))


# --- AB3DMOT csv, KITTI-object frame, RRC 2-D csv --------------------------------------------------

def csv_cases() -> st.SearchStrategy[TextCase]:
    return st.sampled_from(CSV).flatmap(lambda lines: text_cases(lines, ",", start_limit=200, whole_file=False))


def object_cases() -> st.SearchStrategy[TextCase]:
    return text_cases(OBJECT, whole_file=False)


def rrc_cases() -> st.SearchStrategy[TextCase]:
    return st.sampled_from(RRC).flatmap(lambda lines: text_cases(lines, ",", start_limit=200, whole_file=False))


def _csv(case: TextCase) -> None:
    run_text_case("detections (AB3DMOT csv)", read_sequence_csv, case, "0042.txt", sane_sequence)


def _object(case: TextCase) -> None:
    run_text_case("detections (KITTI-object frame)", lambda p: read_object_frame(p, 7), case, "000007.txt",
                  sane_frame)


def _rrc(case: TextCase, probabilities: bool) -> None:
    score_range = (0.0, 1.0) if probabilities else None
    run_text_case("detections (RRC 2-D csv)", lambda p: read_2d_detections(p, score_range), case, "0042.txt",
                  lambda result: sane_2d(result, score_range))


#: Found by this fuzzing: a type code of -1e300 (undefined int64 cast, NumPy warning), a box whose centre
#: height y - h/2 overflows (error without the file), ``1_0`` (error without its line).
CSV_EXAMPLES = [(edited(CSV[0][0], ",", c1="-1e300"),), (edited(CSV[0][0], ",", c7="1.7e308", c11="-1.7e308"),)]
OBJECT_EXAMPLES = [(edited(OBJECT[0], c8="1.7e308", c12="-1.7e308"),), (edited(OBJECT[0], c4="２９８.３"),)]
RRC_EXAMPLES = [(edited(RRC[0][0], ",", c1="1_0"), False)]

test_csv_detections_fuzz_fast, test_csv_detections_fuzz = fuzz_pair(_csv, [csv_cases()], 30, 1000, CSV_EXAMPLES)
test_object_frame_fuzz_fast, test_object_frame_fuzz = fuzz_pair(_object, [object_cases()], 25, 800,
                                                                OBJECT_EXAMPLES)
test_2d_detections_fuzz_fast, test_2d_detections_fuzz = fuzz_pair(_rrc, [rrc_cases(), st.booleans()], 25, 1000,
                                                                  RRC_EXAMPLES)


def test_detection_readers_missing_file_and_directory() -> None:
    check_missing_and_directory("detections (AB3DMOT csv)", read_sequence_csv, "0042.txt")
    check_missing_and_directory("detections (KITTI-object frame)", lambda p: read_object_frame(p, 0), "000000.txt")
    check_missing_and_directory("detections (RRC 2-D csv)", read_2d_detections, "0042.txt")


# --- folder layouts: read_detections picks csv, NNNN/NNNNNN.txt or SSfFFFF.txt --------------------

def _frame_name(sequence: int, subfolder: bool) -> st.SearchStrategy[str]:
    # Frame numbers up to MAX_FRAME are valid (and each frame up to the last gets a record, so numbers
    # between 40 and MAX_FRAME only make examples slow); beyond it the reader must refuse the name.
    number = st.one_of(st.integers(0, 40), st.integers(MAX_FRAME + 1, 10**12),
                       st.sampled_from(("١", "٠٠٧", "０", "x", "")))
    if subfolder:
        return st.one_of(number.map(lambda n: f"{n:06d}.txt" if isinstance(n, int) else f"{n}.txt"),
                         st.sampled_from(("000001.TXT", ".000002.txt", "000003.txt.bak", "readme.md", "3.txt")))
    prefix = f"{sequence:02d}f"
    return st.one_of(number.map(lambda n: f"{prefix}{n:04d}.txt" if isinstance(n, int) else f"{prefix}{n}.txt"),
                     st.sampled_from((f"{sequence:02d}F0001.txt", f"{sequence + 1:02d}f0001.txt", "f0001.txt")))


@st.composite
def folder_cases(draw: st.DrawFn) -> tuple[int, str, list[tuple[str, str | None]]]:
    """(sequence, layout, [(relative name, content or None for a directory)])."""
    sequence = draw(st.sampled_from((0, 3, 12)))
    layout = draw(st.sampled_from(("csv", "subfolder", "pdfmht", "both", "empty", "csv directory")))
    entries: list[tuple[str, str | None]] = []
    if layout == "csv":
        entries.append((f"{sequence:04d}.txt", "\n".join(draw(st.sampled_from(CSV))[:20]) + "\n"))
    if layout == "csv directory":
        entries.append((f"{sequence:04d}.txt", None))
    for subfolder in {"subfolder": (True,), "pdfmht": (False,), "both": (True, False)}.get(layout, ()):
        for name in draw(st.lists(_frame_name(sequence, subfolder), max_size=6, unique=True)):
            lines = draw(st.lists(st.sampled_from(OBJECT), max_size=3))
            content = None if draw(st.integers(0, 9)) == 9 else "\n".join(lines)
            entries.append((f"{sequence:04d}/{name}" if subfolder else name, content))
    return sequence, layout, entries


def _folder(case: tuple[int, str, list[tuple[str, str | None]]]) -> None:
    sequence, _, entries = case
    with scratch_dir() as root:
        folder = root / "detections"
        folder.mkdir()
        for name, content in entries:
            path = folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            if content is None:
                path.mkdir(exist_ok=True)
            else:
                path.write_text(content)
        result, error = call("detections (folder layouts)", lambda: read_detections(folder, sequence))
        if error is not None:
            check_error(error, folder, file_level=(*FILE_LEVEL, "no detections", "frame number"))
        else:
            sane_sequence(result)


#: Found by this fuzzing: a stray frame file 99999999999.txt made the reader build 10¹¹ empty frames.
FOLDER_EXAMPLES = [((0, "subfolder", [("0000/000001.txt", OBJECT[0]), ("0000/99999999999.txt", "")]),)]

test_detection_folders_fuzz_fast, test_detection_folders_fuzz = fuzz_pair(_folder, [folder_cases()], 20, 400,
                                                                          FOLDER_EXAMPLES)


# --- MonoGRNet: per-frame files replayed by the detector plugin --------------------------------------

CALIBRATION = read_calibration(KITTI / "training" / "calib" / "0000.txt")


@st.composite
def monogrnet_cases(draw: st.DrawFn) -> tuple[str, int, TextCase]:
    layout = draw(st.sampled_from(("subfolder", "pdfmht")))
    return layout, draw(st.integers(0, 4)), draw(object_cases())


def _monogrnet(case: tuple[str, int, TextCase]) -> None:
    layout, broken, text = case
    with scratch_dir() as root:
        names = {f: f"0000/{f:06d}.txt" if layout == "subfolder" else f"00f{f:04d}.txt" for f in range(5)}
        for frame, name in names.items():
            path = root / name
            path.parent.mkdir(parents=True, exist_ok=True)
            if frame == broken:
                if text.data is not None:
                    path.write_bytes(text.data)
            else:
                path.write_text("\n".join(OBJECT[frame * 3:frame * 3 + 3]) + "\n")
        detector = MonoGRNet(MonoGRNetParams(path=str(root)))
        info = SequenceInfo(0, np.arange(5), CALIBRATION, np.broadcast_to(np.eye(4), (5, 4, 4)).copy())
        _, error = call("detections (MonoGRNet plugin)", lambda: detector.start_sequence(info))
        if error is not None:
            assert text.data is None or error.path == root / names[broken]
            if text.data is not None:  # a missing frame file is an empty frame: only a present one can fail
                check_error(error, root / names[broken], data=text.data, dirty=text.dirty)
            return
        for frame in range(5):
            with warnings.catch_warnings():
                # Not the reader: the plugin's score → probability map overflows (and then clips to 0.995) for
                # |score| > 7e307 and NumPy warns; plugins/detectors/monogrnet.py is outside this change.
                warnings.filterwarnings("ignore", "overflow encountered", RuntimeWarning)
                detections = detector.detect(FrameInputs(frame, np.eye(4), np.zeros((0, 4, 4))))
            assert_finite(detections.boxes.bev, detections.probability, detections.covariance)
            assert np.all((detections.probability > 0) & (detections.probability < 1))


test_monogrnet_fuzz_fast, test_monogrnet_fuzz = fuzz_pair(_monogrnet, [monogrnet_cases()], 15, 300)


def test_detection_folder_with_a_huge_frame_number_is_one_error() -> None:
    """A stray ``0000/99999999999.txt`` used to make the reader build 10¹¹ empty frames (memory)."""
    with scratch_dir() as root:
        (root / "0000").mkdir()
        (root / "0000" / "000000.txt").write_text(OBJECT[0] + "\n")
        (root / "0000" / "99999999999.txt").write_text("")
        with pytest.raises(InputError) as info:
            read_detections(root, 0)
        check_error(info.value, root / "0000" / "99999999999.txt", file_level=("frame number",))
