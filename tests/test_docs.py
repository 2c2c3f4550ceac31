"""The documentation stands alone: no file points outside the repository, and the docs' links resolve."""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
# The specs the project was started from live outside the repository; their content is in docs/.
OUTSIDE = re.compile(r"MODEL\.md|INTERFACE\.md|PERFORMANCE-NOTES|shared folder|/work/shared")
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def tracked_text_files():
    out = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    for name in out.stdout.splitlines():
        path = ROOT / name
        if path.suffix in (".py", ".md", ".toml", ".sbatch", ".txt", "") and path.is_file():
            yield path


def outside_references(text: str) -> list[str]:
    return OUTSIDE.findall(text)


def broken_links(path: Path, text: str) -> list[str]:
    """Relative links of a Markdown file whose target file, or heading anchor, does not exist."""
    bad = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file) if file else path
        if not dest.exists():
            bad.append(target)
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest.read_text()):
            bad.append(target)
    return bad


def anchors(text: str) -> set:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    out = set()
    for line in text.splitlines():
        m = re.match(r"^#+\s+(.*)$", line)
        if m:
            out.add(re.sub(r"[^\w\- ]", "", m[1].strip().lower()).replace(" ", "-"))
    return out


def test_no_file_points_outside_the_repository():
    hits = {str(p.relative_to(ROOT)): outside_references(p.read_text(errors="replace"))
            for p in tracked_text_files() if p.name != "test_docs.py"}
    assert not {k: v for k, v in hits.items() if v}


def test_the_docs_links_resolve():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "slurm" / "README.md"]
    bad = {str(p.relative_to(ROOT)): broken_links(p, p.read_text()) for p in pages}
    assert not {k: v for k, v in bad.items() if v}


def test_the_checks_catch_a_bad_reference(tmp_path):
    """Negative control: a citation of an outside spec, a missing file and a missing anchor are all caught."""
    assert outside_references("conventions of MODEL.md (the shared folder)") == ["MODEL.md", "shared folder"]
    page = tmp_path / "a.md"
    (tmp_path / "b.md").write_text("# A heading, with `code`\n")
    text = "[x](b.md#a-heading-with-code) [y](c.md) [z](b.md#nowhere) [w](https://example.org)"
    assert broken_links(page, text) == ["c.md", "b.md#nowhere"]
