"""Where a tracker's time goes: ``Tracker.step`` per stage, numba kernel time vs Python glue.

    python bench/run.py --profile [--profile-trackers pdfmht ab3dmot ...]

Why: the frames/s figure says how fast, not where; the next person optimising a tracker should not
have to write a harness first. For any registered tracker this runs ``Tracker.step`` over the paper
scenes' PointRCNN detections under ``cProfile`` and groups the time by *stage*, a function ``step``
calls directly (its callees in the profile's call graph). Within each stage, time spent inside numba
dispatchers (``CPUDispatcher`` calls: the compiled kernels) is "kernel", the rest is "glue" (Python,
NumPy calls, allocation — and cProfile's own overhead, which falls on Python calls only, so glue is
over-stated; compare stages with each other, not with the un-profiled frames/s).

How the kernel time is found: cProfile does not see into a dispatcher call (it is not a Python
function), so during the profiled pass every dispatcher in the globals of the loaded ``framework.*``
and ``plugins.*`` modules is replaced by a timing wrapper that charges its time to the stage on the
call stack (the frame whose caller is ``step``). One un-profiled pass runs first, so that every kernel
is compiled before the wrappers go in (a kernel compiled later would find a wrapper where it expects a
dispatcher); the globals are restored afterwards.
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import CodeType, FrameType, ModuleType
from typing import Any

#: Profiled by default: the paper's tracker and the baseline it is compared with.
DEFAULT_PROFILED = ("pdfmht", "ab3dmot")
DIRECT = "(step itself)"
PROJECT_PACKAGES = ("framework", "plugins")

Key = tuple[str, int, str]  # pstats' function key: file, first line, name


@dataclass
class StageTimes:
    """One stage's calls and seconds (total, of which in numba kernels)."""

    calls: int = 0
    total: float = 0.0
    kernel: float = 0.0
    kernels: dict[str, float] = field(default_factory=dict)

    @property
    def glue(self) -> float:
        return max(self.total - self.kernel, 0.0)


def is_dispatcher(value: object) -> bool:
    """Whether ``value`` is a numba dispatcher (a compiled kernel's Python entry point)."""
    try:
        from numba.core.dispatcher import Dispatcher
    except ImportError:  # no numba: no kernels
        return False
    return isinstance(value, Dispatcher)


def stage_of(frame: FrameType | None, step_code: Any) -> Key | None:
    """The function key of the frame on the stack whose caller runs ``step_code``; None outside ``step``."""
    while frame is not None:
        parent = frame.f_back
        if parent is not None and parent.f_code is step_code:
            code = frame.f_code
            return code.co_filename, code.co_firstlineno, code.co_name
        if frame.f_code is step_code:
            return None  # the kernel was called by step itself
        frame = parent
    return None


def _project_modules() -> list[ModuleType]:
    return [module for name, module in list(sys.modules.items())
            if module is not None and name.split(".", 1)[0] in PROJECT_PACKAGES]


def _timed(dispatcher: Any, name: str, step_code: Any, charge: Callable[[Key | None, str, float], None]) -> Callable:
    """A stand-in for ``dispatcher`` that charges each call's seconds to the stage calling it."""
    clock = time.perf_counter

    def kernel(*args: Any, **kwargs: Any) -> Any:
        start = clock()
        try:
            return dispatcher(*args, **kwargs)
        finally:
            charge(stage_of(sys._getframe(1), step_code), name, clock() - start)
    return kernel


#: The profile's key of the stand-ins (a kernel that ``step`` calls directly shows up as this callee).
WRAPPER_KEY: Key = next((c.co_filename, c.co_firstlineno, c.co_name) for c in _timed.__code__.co_consts
                        if isinstance(c, CodeType))


@contextmanager
def timed_kernels(step_code: Any, charge: Callable[[Key | None, str, float], None]) -> Iterator[int]:
    """Every project module's dispatcher globals wrapped so that each call charges its seconds; yields the count."""
    patched: list[tuple[dict, str, Any]] = []
    for module in _project_modules():
        space = vars(module)
        for attr, value in list(space.items()):
            if is_dispatcher(value):
                patched.append((space, attr, value))
                space[attr] = _timed(value, f"{module.__name__}.{attr}", step_code, charge)
    try:
        yield len(patched)
    finally:
        for space, attr, value in patched:
            space[attr] = value


def _key(code: Any) -> Key:
    return code.co_filename, code.co_firstlineno, code.co_name


def _stage_label(key: Key) -> str:
    filename, line, name = key
    if filename == "~":  # a built-in: pstats writes "<built-in method ...>" in the name
        return name
    return f"{name} ({filename.rsplit('/', 1)[-1]}:{line})"


def profile_tracker(name: str, values: dict, scenes: list) -> dict[str, Any]:
    """Stage table of one tracker over ``scenes`` (as :func:`bench_trackers.prepare` makes them)."""
    from framework.plugins import build_registry

    spec = build_registry().get("tracker", name)

    def one_pass() -> Any:
        tracker = spec.build(values)
        for info, frames in scenes:
            tracker.start_sequence(info)
            for inputs, batches in frames:
                tracker.step(inputs, batches)
        return tracker

    tracker = one_pass()  # compiles every kernel these frames need, before the wrappers go in
    step_code = type(tracker).step.__code__
    stages: dict[Key | None, StageTimes] = defaultdict(StageTimes)

    def charge(stage: Key | None, kernel: str, seconds: float) -> None:
        times = stages[stage]
        times.kernel += seconds
        times.kernels[kernel] = times.kernels.get(kernel, 0.0) + seconds

    profiler = cProfile.Profile()
    with timed_kernels(step_code, charge) as n_kernels:
        profiler.enable()
        one_pass()
        profiler.disable()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]  (documented, untyped)
    step_key = _key(step_code)
    step_calls, _, step_own, step_total = stats[step_key][:4] if step_key in stats else (0, 0, 0.0, 0.0)
    for key, (_, _, _, _, callers) in stats.items():
        if step_key in callers:
            calls, _, _, cumulative = callers[step_key]
            stages[key].calls, stages[key].total = calls, cumulative
    direct = stages.pop(None, StageTimes())
    direct.calls, direct.total = step_calls, step_own
    rows = []
    for key, times in stages.items():
        if key == WRAPPER_KEY:
            continue  # a kernel called by step directly: its time is in step's own (DIRECT) row
        rows.append({"stage": _stage_label(key), **_row(times)})
    rows.sort(key=lambda row: -row["total_s"])
    rows.append({"stage": DIRECT, **_row(direct)})
    return {"tracker": name, "options": values, "frames": sum(len(f) for _, f in scenes), "step_calls": step_calls,
            "step_s": step_total, "kernel_s": sum(t.kernel for t in stages.values()) + direct.kernel,
            "wrapped_kernels": n_kernels, "stages": rows}


def _row(times: StageTimes) -> dict[str, Any]:
    top = sorted(times.kernels.items(), key=lambda item: -item[1])[:3]
    return {"calls": times.calls, "total_s": times.total, "kernel_s": times.kernel, "glue_s": times.glue,
            "top_kernels": [{"kernel": kernel, "s": seconds} for kernel, seconds in top]}


def format_profile(profile: dict[str, Any]) -> str:
    """One tracker's stage table as text: ms per stage, kernel and glue, and the stage's busiest kernel."""
    frames = max(profile["frames"], 1)
    lines = [f"{profile['tracker']} {profile['options'] or ''}: step {profile['step_s'] * 1e3:.0f} ms over "
             f"{profile['frames']} frames ({profile['step_s'] / frames * 1e6:.0f} µs/frame under cProfile), "
             f"kernel {profile['kernel_s'] * 1e3:.0f} ms, {profile['wrapped_kernels']} kernels wrapped",
             f"  {'stage':58s} {'calls':>7s} {'total ms':>9s} {'kernel ms':>9s} {'glue ms':>9s}  busiest kernel"]
    for row in profile["stages"]:
        busiest = row["top_kernels"][0]["kernel"].rsplit(".", 1)[-1] if row["top_kernels"] else ""
        lines.append(f"  {row['stage'][:58]:58s} {row['calls']:7d} {row['total_s'] * 1e3:9.1f} "
                     f"{row['kernel_s'] * 1e3:9.1f} {row['glue_s'] * 1e3:9.1f}  {busiest}")
    return "\n".join(lines)


def profile_trackers(items: list[str], max_frames: int | None = None) -> list[dict[str, Any]]:
    """Profiles of ``items`` (``name`` or ``name:key=value,...``) over the paper scenes (first ``max_frames``)."""
    from pathlib import Path

    bench = str(Path(__file__).resolve().parent)
    if bench not in sys.path:
        sys.path.append(bench)
    import bench_trackers

    scenes = bench_trackers.prepare("pointrcnn", max_frames)
    out = []
    for item in items:
        name, values = bench_trackers.parse_tracker(item)
        out.append(profile_tracker(name, values, scenes))
    return out
