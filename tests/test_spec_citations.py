"""The spec is docs/rules.md, inside the repository.

Every citation of it in a tracked file (the path, a comma and the heading in double quotes,
or the heading in quotes within parentheses after the path) names a heading of docs/rules.md,
and no tracked text file mentions a spec outside the checkout or reaches above the
repository root from ``__file__`` or through a relative Markdown link. Run from a git
checkout (the tracked files are what ``git ls-files`` lists); elsewhere, e.g. from an
unpacked sdist, the tests skip.
"""

import re
import shutil
import subprocess
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[1]
RULES = "docs/rules.md"
CITATION = re.compile(r'docs/rules\.md`{0,2}(?:,(?:\s*#)?\s*"([^"\n]+)"|\s+\("([^"\n]+)"\))')
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.MULTILINE)
TEXT_SUFFIXES = {".py", ".md", ".toml", ".cfg", ".txt"}
TEXT_NAMES = {"Makefile", ".ci/run"}
OUTSIDE_SPEC = re.compile(r"""shared["']?\s*(?:/|,|\)\s*/)\s*["']?spec""")
FROM_FILE_PARENTS = re.compile(r"Path\(__file__\)(?:\.resolve\(\))?\.parents\[(\d+)\]")
FROM_FILE_PARENT_CHAIN = re.compile(r"Path\(__file__\)(?:\.resolve\(\))?((?:\.parent)+)\b")
MARKDOWN_LINK = re.compile(r"\]\(((?:\.\./)+)[^)]*\)")


def _tracked() -> list[str]:
    git = shutil.which("git")
    if git is None:
        pytest.skip("git is not installed: the tracked files cannot be listed")
    top = subprocess.run(
        [git, "rev-parse", "--show-toplevel"], cwd=ROOT, capture_output=True, text=True, check=False
    )
    if top.returncode != 0 or Path(top.stdout.strip()).resolve() != ROOT:
        pytest.skip(f"{ROOT} is not the root of a git checkout: no tracked files to check")
    listed = subprocess.run([git, "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    return [p for p in listed.stdout.decode().split("\0") if p and (ROOT / p).is_file()]


def _text_files() -> dict[str, str]:
    files = {}
    for path in _tracked():
        if PurePosixPath(path).suffix in TEXT_SUFFIXES or path in TEXT_NAMES:
            files[path] = (ROOT / path).read_text(encoding="utf-8", errors="replace")
    return files


def _line(text: str, index: int) -> int:
    return text.count("\n", 0, index) + 1


def test_every_citation_names_a_heading_of_the_rules():
    files = _text_files()
    headings = [h.strip() for h in HEADING.findall(files[RULES])]
    assert len(headings) == len(set(headings)), "docs/rules.md repeats a heading"
    bad, cited = [], set()
    for path, text in files.items():
        for match in CITATION.finditer(text):
            section = match.group(1) or match.group(2)
            if "{" in section:
                continue  # a format string building citations (e.g. in a test), not one
            cited.add(section)
            if section not in headings:
                bad.append(f"{path}:{_line(text, match.start())}: {section!r}")
    assert not bad, "citations of docs/rules.md naming no heading there:\n" + "\n".join(bad)
    # the package itself cites the sections that define the env (a check with teeth)
    assert {"One time step", "Blue's actions", "Rewards", "Presets"} <= cited


def test_nothing_reads_or_names_a_spec_outside_the_repository():
    bad = []
    for path, text in _text_files().items():
        depth = len(PurePosixPath(path).parts)  # parents[depth - 1] of the file is the root
        for match in OUTSIDE_SPEC.finditer(text):
            bad.append(f"{path}:{_line(text, match.start())}: names the outside spec")
        for match in FROM_FILE_PARENTS.finditer(text):
            if int(match.group(1)) >= depth:
                bad.append(f"{path}:{_line(text, match.start())}: {match.group(0)} is above the root")
        for match in FROM_FILE_PARENT_CHAIN.finditer(text):
            if match.group(1).count(".parent") > depth:
                bad.append(f"{path}:{_line(text, match.start())}: {match.group(0)} is above the root")
        if path.endswith(".md"):
            for match in MARKDOWN_LINK.finditer(text):
                if match.group(1).count("../") >= depth:
                    bad.append(
                        f"{path}:{_line(text, match.start())}: link {match.group(0)} leaves the repository"
                    )
    assert not bad, "\n".join(bad)
