"""The README's pictures: each one it shows is committed, small, a real PNG, and made by a
command the README names."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

Image = pytest.importorskip("PIL.Image")

ROOT = Path(__file__).resolve().parents[2]


def test_readme_pictures_are_committed_small_and_named_by_a_command():
    readme = (ROOT / "README.md").read_text()
    shown = re.findall(r"!\[[^\]]*\]\((docs/images/[\w.-]+\.png)\)", readme)
    assert {Path(p).stem for p in shown} == {"bev", "errors", "summary", "curves"}
    for picture in shown:
        path = ROOT / picture
        assert path.stat().st_size < 300_000, picture
        with Image.open(path) as image:
            assert image.format == "PNG" and min(image.size) >= 300
        assert re.search(rf"easypoly viz \w+ [^`]*?--out {re.escape(picture)}", readme), picture
