"""While numba compiles, the progress bar says "compiling <kernel>" without an ETA, then is restored."""

from __future__ import annotations

import io

from numba import njit
from tqdm import tqdm

from framework.timing import CompileClock, CompileNotice


def test_the_bar_says_compiling_while_a_kernel_compiles_and_is_restored_after() -> None:
    seen: list[str] = []

    @njit  # a fresh function (no cache): calling it compiles, which numba announces as an event
    def add_one(x: int) -> int:
        return x + 1

    out = io.StringIO()
    bar = tqdm(range(3), desc="scene 0000", file=out, disable=False)
    notice = CompileNotice(bar)
    clock = CompileClock()

    def spy(name: str | None) -> None:
        notice(name)
        seen.append(bar.desc)

    with clock.installed(), clock.observed(spy):
        for _ in bar:
            add_one(1)
    assert clock.compilations == 1
    assert seen[0].startswith("scene 0000: compiling ") and seen[0].endswith(".add_one (numba, first run only)")
    assert seen[1] == "scene 0000"
    assert bar.desc == "scene 0000" and bar.bar_format is None
    assert clock.observers == []  # the observer is removed after its block


def test_a_disabled_bar_is_left_alone() -> None:
    bar = tqdm(range(1), desc="x", disable=True)
    notice = CompileNotice(bar)
    notice("kernel")  # nothing to write on, nothing raised
    notice(None)
