"""The repository at another git revision, for the benchmarks that time before against after.

``python -m tools.bench.law --baseline REV`` and ``python -m tools.bench.physics --baseline REV``
read the modules they compare with from git; :func:`git` is how both ask.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
"""The repository's top folder (where ``git`` runs)."""


def git(*args: str) -> str:
    """Standard output of ``git ARGS`` run in :data:`ROOT`.

    Raises ``ValueError`` naming the command and git's own message when git fails (an unknown
    revision, a path missing at it), so that a benchmark can report it as a usage error.
    """
    done = subprocess.run(
        ["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise ValueError(f"git {' '.join(args)}: {done.stderr.strip()}")
    return done.stdout
