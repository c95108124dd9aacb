"""One line, never a traceback (issue 13, item 6): seed, results_dir, disk full, read-only, a YAML syntax
error in a config file, Ctrl-C; ``debug=true`` still shows the traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SCENES = 'dataset.scenes=["3:0-40"]'  # 108 labelled car rows (scene 0 has no car before frame 109)
ENV = {**os.environ, "MPLBACKEND": "Agg", "HYDRA_FULL_ERROR": "0"}


def run_cli(*args: str, cwd: Path, prelude: str = "") -> subprocess.CompletedProcess:
    """``run.py`` with ``args``; ``prelude`` is Python run first in the same process (to simulate a fault)."""
    code = f"{prelude}\nimport runpy, sys\nsys.argv = ['run.py', *{list(args)!r}, 'progress=false']\n" \
           f"runpy.run_path({str(REPO / 'run.py')!r}, run_name='__main__')"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, env=ENV,
                          timeout=600)


def one_error_line(result: subprocess.CompletedProcess) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    return lines[0]


def test_negative_seed(tmp_path: Path) -> None:
    line = one_error_line(run_cli("seed=-1", f"results_dir={tmp_path}", cwd=tmp_path))
    assert "seed=-1" in line


def test_results_dir_that_is_a_file_or_empty(tmp_path: Path) -> None:
    file = tmp_path / "a_file"
    file.write_text("x")
    assert "a_file" in one_error_line(run_cli(f"results_dir={file}", cwd=tmp_path))
    assert "results_dir" in one_error_line(run_cli("results_dir=", cwd=tmp_path))
    assert not Path("/runs").exists()


def _fault(errno_name: str) -> str:
    """A prelude that makes every atomic result write fail with ``errno_name`` (disk full, read-only)."""
    return ("import errno, framework.io as io\n"
            "def _fail(path, *args, **kwargs):\n"
            f"    raise OSError(errno.{errno_name}, os.strerror(errno.{errno_name}), str(path))\n"
            "import os\n"
            "io.atomic_write_text = _fail\n")


def test_disk_full_and_read_only_file_system(tmp_path: Path) -> None:
    full = one_error_line(run_cli(SCENES, "tracker=none", f"results_dir={tmp_path / 'r1'}", cwd=tmp_path,
                                  prelude=_fault("ENOSPC")))
    assert "No space left on device" in full and "run the same command again" in full
    read_only = one_error_line(run_cli(SCENES, "tracker=none", f"results_dir={tmp_path / 'r2'}", cwd=tmp_path,
                                       prelude=_fault("EROFS")))
    assert "Read-only file system" in read_only
    assert not list((tmp_path / "r1").rglob("metrics.json"))


def test_yaml_syntax_error_in_a_config_file(tmp_path: Path) -> None:
    conf = tmp_path / "conf" / "experiment"
    conf.mkdir(parents=True)
    (conf / "broken.yaml").write_text("# @package _global_\nseed: [1, 2\n")
    line = one_error_line(run_cli(f"--config-dir={tmp_path / 'conf'}", "+experiment=broken",
                                  f"results_dir={tmp_path}", cwd=tmp_path))
    assert "broken" in line or "yaml" in line.lower()


def test_debug_true_shows_the_traceback(tmp_path: Path) -> None:
    result = run_cli("seed=-1", "debug=true", f"results_dir={tmp_path}", cwd=tmp_path)
    assert result.returncode != 0 and "Traceback" in result.stderr


def test_ctrl_c_says_how_to_resume_and_exits_130(tmp_path: Path) -> None:
    # The run is held after its first scene: it writes a marker, then sleeps 60 s (Ctrl-C interrupts the sleep).
    # The signal is sent once the marker exists, so it lands mid-run however fast the run is (a whole run can end
    # within a second) and however slow (a first run on a fresh clone compiles its numba kernels first).
    held = tmp_path / "held"
    # SIGINT's default handler is set explicitly: a child of a background job inherits SIGINT ignored.
    code = ("import pathlib, runpy, signal, sys, time\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"
            "import framework.runner as runner\nscene = runner.run_scene\n"
            "def held(*args, **kwargs):\n    out = scene(*args, **kwargs)\n"
            f"    pathlib.Path({str(held)!r}).touch()\n    time.sleep(60)\n    return out\n"
            "runner.run_scene = held\n"
            f"sys.argv = ['run.py', 'progress=false', 'results_dir={tmp_path}']\n"
            f"runpy.run_path({str(REPO / 'run.py')!r}, run_name='__main__')")
    process = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600
    run_dir = tmp_path / "runs" / "pointrcnn" / "pdfmht"
    while not held.exists() and process.poll() is None and time.monotonic() < deadline:  # the run is held
        time.sleep(0.2)
    assert held.exists() and list(run_dir.glob(".staging-*")), "the run did not reach its first scene's end"
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr
    assert "interrupted; run the same command again to resume" in stderr and "Traceback" not in stderr
    assert not (run_dir / "metrics.json").exists() and not list(run_dir.glob(".staging-*"))
