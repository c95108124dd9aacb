"""Column checks shared by the records of :mod:`framework.types`: copy-and-freeze, check-in-place, extras.

Why apart from the records: the rules for one column (dtype, trailing shape, length, finite values,
read-only) are the same for every record and for both ways a record is made (the checking constructor and
the boundary check of a ``trusted`` record), so they live once, here.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from framework.errors import RecordError


def frozen_column(array: object, dtype: type, name: str, shape_tail: tuple[int, ...] = ()) -> NDArray:
    """Return a read-only contiguous copy of ``array`` with checked trailing shape and finite values.

    Kept lean (method calls, one pass each) because every frame builds a few of these records.
    """
    out = np.array(array, dtype=dtype, order="C")  # always a copy: the caller may reuse its buffer
    if out.ndim != 1 + len(shape_tail) or out.shape[1:] != shape_tail:
        if out.ndim == 0 and not shape_tail:
            out = out.reshape(1)
        elif out.size == 0:
            out = out.reshape((0, *shape_tail))
        else:
            raise RecordError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}); got {out.shape}")
    if out.dtype.kind == "f" and not np.isfinite(out).all():
        raise RecordError(f"{name} contains NaN or infinity")
    out.flags.writeable = False
    return out


def check_column(value: object, dtype: type, name: str, n: int | None, shape_tail: tuple[int, ...] = ()) -> None:
    """The checks of :func:`frozen_column` on an existing array, without copying: dtype, shape, length, finiteness."""
    if not isinstance(value, np.ndarray) or value.dtype != dtype:
        raise RecordError(f"{name} must be a {np.dtype(dtype).name} array; got "
                          f"{getattr(value, 'dtype', type(value).__name__)}")
    if value.ndim != 1 + len(shape_tail) or value.shape[1:] != shape_tail:
        raise RecordError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}); got {value.shape}")
    if n is not None and len(value) != n:
        raise RecordError(f"{name} has {len(value)} rows, expected {n}")
    if value.dtype.kind == "f" and not np.isfinite(value).all():
        raise RecordError(f"{name} contains NaN or infinity")


def read_only(array: NDArray) -> NDArray:
    array.flags.writeable = False
    return array


def checked_extras(extras: Mapping[str, NDArray], n: int, owner: str) -> Mapping[str, NDArray]:
    checked = {}
    for key, value in extras.items():
        arr = np.array(value, copy=True)
        if len(arr) != n:
            raise RecordError(f"{owner} extra column {key!r} has {len(arr)} rows, expected {n}")
        arr.flags.writeable = False
        checked[key] = arr
    return MappingProxyType(checked)
