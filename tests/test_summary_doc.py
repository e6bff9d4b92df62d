"""docs/summary.md documents every key a flight summary holds."""

from __future__ import annotations

import json
import re
from pathlib import Path

from tools import sim

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "mission_files"


def _documented() -> set[str]:
    text = (REPO / "docs" / "summary.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| (`[^|]+`) \|", text, flags=re.MULTILINE)
    return {key for row in rows for key in re.findall(r"`([a-z_0-9]+)`", row)}


def test_every_key_of_a_goal_and_a_loiter_summary_is_documented(tmp_path: Path) -> None:
    keys: set[str] = set()
    for name in ("fw3_tower.toml", "fw5_loiter.toml"):
        out = tmp_path / name
        sim.main([str(MISSIONS / name), "--out", str(out), "--quiet", "--no-plots"])
        keys |= set(json.loads((out / "summary.json").read_text()))
    assert keys - _documented() == set()
