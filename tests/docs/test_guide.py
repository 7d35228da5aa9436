"""The user's guide runs: every command of every ``sh`` block in docs/guide/, in order, as one
shell session (variables such as ``$RUN`` carry from page to page, as they would for a reader
following the guide), with the substitutions each page declares for the hardware this machine
lacks (the emulator for a Tello, a public video for a webcam, public photos for yours)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

GUIDE = Path(__file__).resolve().parents[2] / "docs" / "guide"
BLOCK = re.compile(r"(?:<!--\s*test:(?P<directive>.*?)-->\s*\n)?```sh\n(?P<body>.*?)```", re.S)
REPLACE = re.compile(r'replace "(?P<old>.*?)" with "(?P<new>.*?)"')


def guide_pages() -> list[Path]:
    """The pages in the order the guide's index lists them."""
    index = (GUIDE / "README.md").read_text()
    return [GUIDE / name for name in re.findall(r"\]\(([\w-]+\.md)\)", index)]


def guide_blocks() -> list[tuple[str, str, list[tuple[str, str]]]]:
    """(page, block text as written, substitutions) for every sh block."""
    out = []
    for page in guide_pages():
        for m in BLOCK.finditer(page.read_text()):
            subs = [(r["old"], r["new"]) for r in REPLACE.finditer(m["directive"] or "")]
            out.append((page.name, m["body"], subs))
    return out


def test_the_guide_lists_every_page_and_every_substitution_applies() -> None:
    pages = {p.name for p in guide_pages()}
    assert pages == {p.name for p in GUIDE.glob("*.md")} - {"README.md"}
    blocks = guide_blocks()
    assert len(blocks) >= 12
    for page, body, subs in blocks:
        for old, _new in subs:
            assert old in body, f"{page}: a declared substitution no longer matches its block: {old!r}"
    # every hardware-dependent command declares its stand-in
    for page, body, subs in blocks:
        for needs in ("--drone tello", "igate enrol webcam", "capture webcam", "~/"):
            if needs in body:
                assert any(old in needs or needs in old for old, _ in subs), f"{page}: {needs!r} has no stand-in"


def _people(shared_data: Path, root: Path) -> Path:
    g = shared_data / "images" / "google_samples"
    (root / "woman").mkdir(parents=True)
    for name in ("pointing_up.jpg", "thumbs_up.jpg"):
        shutil.copy(g / name, root / "woman" / name)
    for i, p in enumerate(sorted((shared_data / "images" / "hagrid_sample" / "call").glob("*.jpg"))):
        (root / f"person{i}").mkdir()
        shutil.copy(p, root / f"person{i}" / p.name)
    return root


@pytest.mark.slow
def test_every_command_in_the_guide_runs(tmp_path: Path, shared_data: Path) -> None:
    lines = ["set -euo pipefail"]
    for page, body, subs in guide_blocks():
        for old, new in subs:
            body = body.replace(old, new)
        for cmd in body.strip().splitlines():
            if cmd.strip() and not cmd.lstrip().startswith("#"):
                lines.append(f"echo {_shq(f'### {page}: {cmd}')} >&2")
                lines.append(cmd)
    script = "\n".join(lines) + "\n"
    (tmp_path / "guide.sh").write_text(script)
    env = {**__import__("os").environ, "VIDEO": str(shared_data / "videos" / "gesture_recognizer_test_video.mp4"),
           "PHOTOS": str(_people(shared_data, tmp_path / "people")), "DATA": str(shared_data)}
    r = subprocess.run(["bash", str(tmp_path / "guide.sh")], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=1800)
    ran = [ln for ln in r.stderr.splitlines() if ln.startswith("### ")]
    assert r.returncode == 0, f"stopped after: {ran[-1] if ran else '(none)'}\n{r.stderr[-3000:]}"
    assert len(ran) == sum(1 for ln in script.splitlines() if ln.startswith("echo '### "))
    assert (tmp_path / "flight.rrd").stat().st_size > 100_000 and (tmp_path / "model.npz").is_file()


def _shq(s: str) -> str:
    return "'" + s.replace("'", "'\"'\"'") + "'"
