"""Every Python block of README.md and the user's guide (docs/guide/*.md) runs as written."""

import os
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "guide"
FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks():
    for page in [ROOT / "README.md", *sorted(GUIDE.glob("*.md"))]:
        for k, m in enumerate(FENCE.finditer(page.read_text())):
            yield pytest.param(m.group(1), id=f"{page.name}#{k}")


def test_the_guide_has_python_blocks():
    assert len(list(blocks())) >= 4


@pytest.mark.parametrize("code", list(blocks()))
def test_guide_block_runs(code, tmp_path, monkeypatch):
    # in a scratch folder that sees the repository's configs, so that outputs stay out of the tree
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "<guide>", "exec"), {"__name__": "__guide__"})
