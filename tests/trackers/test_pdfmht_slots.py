"""The one state record of PDFMHT (:mod:`plugins.trackers.pdfmht.slots`): take and assign move every field."""

from __future__ import annotations

import numpy as np

from plugins.trackers.pdfmht.slots import FIELDS, Slots


def _filled(k: int) -> Slots:
    s = Slots(k)
    s.mean[:] = np.arange(k)[:, None]
    s.cov[:] = np.arange(k)[:, None, None]
    s.label[:] = np.arange(k) + 10
    for i, name in enumerate(FIELDS):
        getattr(s, name)[:] = np.arange(k) + 0.1 * (i + 1)
    s.lasers["laser3"] = np.arange(k) + 0.5
    s.next_label = 42
    return s


def test_take_copies_every_field_with_repeats_and_assign_writes_them_back_in_front() -> None:
    s = _filled(4)
    children = s.take(np.array([2, 2, 0]))
    assert children.capacity == 3 and children.next_label == 42
    children.exist[0] = -1.0  # a copy, not a view
    assert s.exist[2] == 2.1
    s.assign(children.take(np.array([1, 2])))
    assert s.capacity == 4 and s.next_label == 42
    np.testing.assert_array_equal(s.mean[:, 0], [2, 0, 0, 0])
    np.testing.assert_array_equal(s.label, [12, 10, 0, 0])
    np.testing.assert_array_equal(s.exist, [2.1, 0.1, 0.0, 0.0])  # the rest are free
    np.testing.assert_array_equal(s.lasers["laser3"], [2.5, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(s.cov[3], np.eye(7))


def test_reset_frees_every_slot_and_forgets_lasers_and_labels() -> None:
    s = _filled(3)
    s.kill(np.array([1]))
    assert s.alive.tolist() == [True, False, True]
    s.reset()
    assert not s.alive.any() and s.lasers == {} and s.next_label == 1 and s.capacity == 3
    np.testing.assert_array_equal(s.reported_score, 0.0)
