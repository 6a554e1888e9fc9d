"""The user's documents say what is true now: tables made from the records, no history in them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
USER_DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
HEX = re.compile(r"\b[0-9a-f]{7,40}\b")
DIARY = re.compile(r"/tmp\b|\bthis session\b|\blast session\b|\bthe machine before\b", re.I)


def test_readme_benchmark_tables_are_made_from_the_records():
    r = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "make_tables.py"), "--check"], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr


def test_readme_is_a_guide_of_at_most_300_lines():
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 300


@pytest.mark.parametrize("path", USER_DOCS, ids=lambda p: p.name)
def test_user_documents_carry_no_commit_hashes_or_diary(path):
    text = path.read_text(encoding="utf-8")
    hashes = [h for h in HEX.findall(text) if re.search(r"[a-f]", h) and re.search(r"\d", h)]
    assert not hashes, f"{path.name} names commits: {hashes[:5]}"
    diary = DIARY.findall(text)
    assert not diary, f"{path.name} carries a diary phrase: {diary[:5]}"
