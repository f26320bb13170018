"""The README and the manual in docs/: generated parts are fresh, every relative link resolves.

Cheap and offline: only files of this repository are read (web links are not followed).
"""
from __future__ import annotations

import re
import subprocess
import sys
import unicodedata
from pathlib import Path
from urllib.parse import unquote

import pytest

from rope_sim.core import params as P

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
PAGES = sorted((REPO / "docs").rglob("*.md"))
MARKDOWN = [README, *PAGES]
README_MAX_LINES = 250  # a landing page; the manual is in docs/

LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")


def _prose_lines(text: str):
    """(line number, line) outside fenced code blocks, with inline code spans blanked."""
    fence = None
    for number, line in enumerate(text.splitlines(), 1):
        stripped = line.lstrip()
        if fence is None and (stripped.startswith("```") or stripped.startswith("~~~")):
            fence = stripped[:3]
            continue
        if fence is not None:
            if stripped.startswith(fence):
                fence = None
            continue
        yield number, re.sub(r"`[^`]*`", lambda m: " " * len(m.group()), line)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"`([^`]*)`", r"\1", heading)
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)  # a link's text only
    text = text.strip().lower()
    out = []
    for ch in text:
        cat = unicodedata.category(ch)
        if ch in "-_" or cat[0] in "LN" or cat == "Mn":
            out.append(ch)
        elif ch == " ":
            out.append("-")
    return "".join(out)


def _headings_raw(path: Path):
    fence = None
    for line in path.read_text().splitlines():
        s = line.lstrip()
        if fence is None and s.startswith(("```", "~~~")):
            fence = s[:3]
            continue
        if fence is not None:
            if s.startswith(fence):
                fence = None
            continue
        m = HEADING.match(line)
        if m:
            yield m.group(2)


def anchors_of(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    found = set()
    for heading in _headings_raw(path):
        slug = _slug(heading)
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        found.add(slug if n == 0 else f"{slug}-{n}")
    return found


def relative_links(path: Path):
    for number, line in _prose_lines(path.read_text()):
        for m in LINK.finditer(line):
            target = m.group(1)
            if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):
                continue  # http:, https:, mailto: ...
            yield number, target


def broken_links(path: Path) -> list[str]:
    problems = []
    for number, target in relative_links(path):
        file_part, _, fragment = target.partition("#")
        dest = path if not file_part else (path.parent / unquote(file_part)).resolve()
        where = f"{path.relative_to(REPO)}:{number}: {target}"
        if not dest.exists():
            problems.append(f"{where}: no such file")
            continue
        if REPO not in dest.parents and dest != REPO:
            problems.append(f"{where}: points outside the repository")
            continue
        if fragment:
            if dest.suffix != ".md":
                problems.append(f"{where}: an anchor into a file that is not Markdown")
            elif unquote(fragment) not in anchors_of(dest):
                problems.append(f"{where}: no heading with anchor #{fragment} in {dest.relative_to(REPO)}")
    return problems


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_and_anchor_resolves(path):
    assert broken_links(path) == []


def test_the_link_check_catches_a_missing_file_and_a_missing_anchor(tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    (tmp_path / "b.md").write_text("# Title\n\n## Two words, `code`!\n\n## Two words, `code`!\n")
    page = tmp_path / "a.md"
    page.write_text("[ok](b.md#two-words-code) [dup](b.md#two-words-code-1) [web](https://x.org/y)\n"
                    "`[code](nope.md)` [gone](nope.md) [bad](b.md#nope) [self](#here)\n\n"
                    "```\n[fenced](nope.md)\n```\n\n## Here\n")
    found = broken_links(page)
    assert len(found) == 2, found
    assert "nope.md: no such file" in found[0]
    assert "#nope" in found[1]


def test_slugs_follow_github():
    assert _slug("The `sim` executable: ROS 2 interface") == "the-sim-executable-ros-2-interface"
    assert _slug("Held keys in a terminal, and the trade-off of `key_timeout`") == \
        "held-keys-in-a-terminal-and-the-trade-off-of-key_timeout"
    assert _slug("For ROS 2 users: colcon, `ros2 run`, `ros2 launch`") == "for-ros-2-users-colcon-ros2-run-ros2-launch"


def test_readme_is_a_landing_page_that_links_every_page():
    text = README.read_text()
    assert len(text.splitlines()) <= README_MAX_LINES
    linked = {(README.parent / t.partition("#")[0]).resolve() for _, t in relative_links(README)}
    missing = [str(p.relative_to(REPO)) for p in PAGES if p.resolve() not in linked]
    assert missing == [], f"docs pages the README does not link: {missing}"


def test_parameters_page_is_built_from_the_table():
    proc = subprocess.run([sys.executable, "-m", "rope_sim.tools.build_docs", "--check"],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert P.markdown_table() in (REPO / "docs" / "parameters.md").read_text()


def _pages_in(tmp_path, monkeypatch):
    """build_docs pointed at copies of its two pages in tmp_path; returns the module and the copies."""
    from rope_sim.tools import build_docs

    params_page, objects_page = tmp_path / "parameters.md", tmp_path / "objects.md"
    params_page.write_text(build_docs.PAGE.read_text())
    objects_page.write_text(build_docs.OBJECTS_PAGE.read_text())
    monkeypatch.setattr(build_docs, "PAGE", params_page)
    monkeypatch.setattr(build_docs, "OBJECTS_PAGE", objects_page)
    monkeypatch.setattr(build_docs, "ROOT", tmp_path)
    return build_docs, params_page, objects_page


def test_stale_parameters_page_is_reported(tmp_path, monkeypatch):
    build_docs, page, _ = _pages_in(tmp_path, monkeypatch)
    page.write_text(build_docs.build().replace("| `gravity` |", "| `gravitas` |"))
    assert build_docs.main(["--check"]) == 1
    assert build_docs.main([]) == 0
    assert build_docs.main(["--check"]) == 0
    assert page.read_text() == build_docs.build()


def test_objects_page_tables_are_built_from_the_type_table():
    """Every object type and every property of it, with unit, default and range, is a row of the page."""
    from rope_sim.core.object_types import TYPES
    from rope_sim.tools import build_docs

    text = (REPO / "docs" / "objects.md").read_text()
    assert build_docs.build_objects(text) == text
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    for name, t in TYPES.items():
        assert f"| `{name}` | {t.what} | {t.shape} |" in rows
        for key, p in t.props.items():
            row = next(r for r in rows if r.startswith(f"| `{name}` | `{key}` |"))
            cells = [c.strip() for c in row.strip("|").split("|")]
            assert cells[2] == (p.unit or "—") and float(cells[3]) == p.default, row
            assert cells[4] == build_docs._range(p) and cells[5] == p.doc, row
    assert build_docs._range(TYPES["crate"].props["mass"]) == "(0, 1e6]"  # lo excluded, hi included
    assert build_docs._range(TYPES["conveyor"].props["friction"]) == "[0, 10]"
    assert build_docs._range(TYPES["lever"].props["pivot_x"]) == "any"


def test_stale_objects_page_is_reported(tmp_path, monkeypatch):
    from rope_sim.core.object_types import TYPES, Prop

    build_docs, _, page = _pages_in(tmp_path, monkeypatch)
    fresh = page.read_text()
    page.write_text(fresh.replace("| `crate` | `mass` | kg | 2 |", "| `crate` | `mass` | kg | 5 |"))
    assert build_docs.main(["--check"]) == 1
    assert build_docs.main([]) == 0
    assert page.read_text() == fresh  # the hand-written rest of the page is kept as it was
    # A property added to the table makes the page stale until it is rebuilt.
    monkeypatch.setitem(TYPES["crate"].props, "bounce", Prop(0.0, "", 0.0, 1.0, doc="restitution"))
    assert build_docs.main(["--check"]) == 1
    assert build_docs.main([]) == 0
    assert "| `crate` | `bounce` | — | 0 | [0, 1] | restitution |" in page.read_text()


def test_objects_page_without_the_markers_is_an_error(tmp_path, monkeypatch, capsys):
    build_docs, _, page = _pages_in(tmp_path, monkeypatch)
    page.write_text("# Level objects\n\nNo generated tables here.\n")
    assert build_docs.main(["--check"]) == 1
    assert build_docs.main([]) == 1
    assert "markers are missing" in capsys.readouterr().err
    assert page.read_text() == "# Level objects\n\nNo generated tables here.\n"  # nothing written


def test_the_readme_picture_shows_the_level_the_avatar_and_the_rope():
    """The committed screenshot (tools/rerun_screenshot.py) is of the world view: level blocks, the
    avatar and the straight rope are drawn in it, the avatar below the rope's anchor (upright)."""
    import numpy as np
    from PIL import Image

    from rope_sim.adapters.rerun_log import AVATAR_COLOR, BLOCK_FILL, ROPE_COLORS

    shot = REPO / "docs" / "images" / "rerun_view.png"
    assert shot.name in README.read_text()
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    world = img[:, : int(img.shape[1] * 0.6)]  # the plots on the right use the same colours

    def mask(rgb, tol=40):
        return np.all(np.abs(world - np.array(rgb[:3])) <= tol, axis=-1)

    rope, avatar, blocks = mask(ROPE_COLORS["straight"]), mask(AVATAR_COLOR), mask(BLOCK_FILL)
    assert rope.sum() > 100 and avatar.sum() > 50
    assert blocks.mean() > 0.05  # the level's walls, floor, ceiling and blocks
    assert np.nonzero(avatar)[0].mean() > np.nonzero(rope)[0].min() + 50  # below the anchor


def test_the_architecture_map_names_files_that_exist():
    package = REPO / "src" / "rope_sim" / "rope_sim"
    text = (REPO / "docs" / "architecture.md").read_text()
    named = set(re.findall(r"(?<![\w/.])((?:[a-z_]+/)*[a-z_]+\.py)\b", text))
    assert len(named) > 15  # the map names the files a frame passes
    missing = sorted(n for n in named if not ((package / n).exists() or (REPO / n).exists()))
    assert missing == [], f"docs/architecture.md names files that do not exist: {missing}"
