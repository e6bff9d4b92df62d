"""Child processes of the tests: Python run the way a user runs it, and a clean stop.

Every test that starts a program or a fresh interpreter does it from the repository's top
folder with the current interpreter and waits with a timeout, never a sleep; these helpers are
that one definition.
"""

from __future__ import annotations

import subprocess
import sys
import threading
from collections.abc import Mapping
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent

__all__ = ["REPO_ROOT", "python_output", "run_module", "stop"]


def run_module(
    module: str, *args: str, timeout_s: float, env: Mapping[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """``python -m MODULE ARGS`` in the repository, its output captured as text."""
    return _run(["-m", module, *args], timeout_s, env)


def python_output(code: str, *, timeout_s: float, env: Mapping[str, str] | None = None) -> str:
    """Standard output of ``python -c CODE`` in a fresh interpreter, which must exit 0.

    The assertion on a failure carries the child's stderr (its traceback).
    """
    done = _run(["-c", code], timeout_s, env)
    assert done.returncode == 0, done.stderr
    return done.stdout


def stop(proc: subprocess.Popen[str], reader: threading.Thread, timeout_s: float) -> None:
    """SIGTERM ``proc`` if it still runs (SIGKILL after ``timeout_s``), then join its reader."""
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=timeout_s)
    reader.join(timeout=timeout_s)


def _run(
    args: list[str], timeout_s: float, env: Mapping[str, str] | None
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, *args],
        cwd=REPO_ROOT,
        env=None if env is None else dict(env),
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
