"""benchmarks/ holds the runs its notes and tables cite, and they cite no run it lacks.

Every JSON file under benchmarks/ must be cited by a markdown file under benchmarks/ or by the
README, and every benchmarks file a markdown names must exist. A citation is a path in the
text, read from the repository root, from benchmarks/ or from the markdown's own folder:

- a file's path, or a pattern of paths, as the notes write them: ``*`` (any part of a name),
  ``<name>`` (any part), ``<A|B>`` and ``{A,B}`` (one of those), ``[_seed3000]`` (optional);
- a bare file name (no folder), for every file of that name (``report.json``: each run's);
- a folder at least two below benchmarks/ (``benchmarks/rl/runs/sac_point_nav_s0/``), for the
  files directly in it; a whole group folder (``benchmarks/cpu/``) cites none of its files.

A run no markdown cites belongs in git history, not in the tree.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[1]
_PART = r"(?:[\w.*|-]|<[\w|.-]+>|\{[\w.,-]*\}|\[(?:[\w.|-]|<[\w|.-]+>)+\])"
_TOKEN = re.compile(rf"(?<![\w.:/-]){_PART}+(?:/{_PART}+)*/?")
_EXT = re.compile(r"\.(?:json|log|csv|md|png|zip|npz|pkl|py|sh)$")
# What a run leaves (and the tables): a path of these that a note names must exist. Probe
# scripts a note names (mujoco42/FINDINGS.md's, kept in /tmp) are no run.
_RUN_FILE = re.compile(r"\.(?:json|log|csv|md|png|zip|npz|pkl)$")


def tracked(root: Path = ROOT) -> list[str]:
    """The repository's tracked files (paths relative to ``root``)."""
    out = subprocess.run(["git", "ls-files"], cwd=root, capture_output=True, text=True,
                         check=True).stdout
    return [line for line in out.splitlines() if (root / line).exists()]


def markdowns(files: list[str]) -> list[str]:
    return [f for f in files if f.endswith(".md") and (f.startswith("benchmarks/")
                                                       or f == "README.md")]


def pattern_regex(text: str) -> re.Pattern[str]:
    """``text`` (a path pattern as the notes write it) as a regex for whole paths."""
    out, i = "", 0
    while i < len(text):
        c = text[i]
        if c in "<{[":
            j = text.index({"<": ">", "{": "}", "[": "]"}[c], i)
            inner = text[i + 1:j]
            if c == "[":  # an optional part, itself a pattern
                out += "(?:" + pattern_regex(inner).pattern[:-1] + ")?"
            elif c == "<" and "|" not in inner:
                out += "[^/]*"  # <name>: a placeholder
            else:
                options = inner.split("|" if c == "<" else ",")
                out += "(?:" + "|".join(map(re.escape, options)) + ")"
            i = j + 1
            continue
        out += "[^/]*" if c == "*" else re.escape(c)
        i += 1
    return re.compile(out + "$")


def tokens(text: str) -> Iterator[str]:
    """The path-like words of a markdown: with a folder, or a file name with an extension.
    A path right after ``COMMIT:`` (``git show 8662b04:benchmarks/...``) names history and is
    left out by the look-behind."""
    for match in _TOKEN.finditer(text):
        token = match.group(0).rstrip(".,;")
        if token.startswith("<") and token.endswith(">"):  # an XML tag of the README's MJCF
            continue
        if "/" in token.rstrip("/") or _EXT.search(token):
            yield token


def citations(files: list[str], root: Path = ROOT
              ) -> tuple[dict[str, set[str]], list[tuple[str, str]]]:
    """(benchmarks file -> the markdowns citing it, [(markdown, missing path)]) for the
    tracked ``files`` of the repository at ``root``."""
    bench = [f for f in files if f.startswith("benchmarks/")]
    folders = {str(PurePosixPath(f).parent) for f in bench}
    cited: dict[str, set[str]] = {}
    missing = []
    for md in markdowns(files):
        here = str(PurePosixPath(md).parent)
        for token in tokens((root / md).read_text()):
            path = token.rstrip("/")
            if "/" not in path:  # a bare file name: every file of that name
                rx = pattern_regex(path)
                hits = [f for f in bench if rx.match(PurePosixPath(f).name)]
            else:
                bases = {"", "benchmarks/", "" if here == "." else here + "/"}
                hits = []
                for base in bases:
                    rx = pattern_regex(base + path)
                    if _EXT.search(path):
                        hits += [f for f in bench if rx.match(f)]
                    else:  # a folder: its own files, if it is below a group folder
                        hits += [f for f in bench if rx.match(str(PurePosixPath(f).parent))
                                 and str(PurePosixPath(f).parent).count("/") >= 2]
                named = any(b + path in folders or (root / (b + path)).exists() for b in bases)
                if not hits and not named and _RUN_FILE.search(path) and _in_benchmarks(
                        root, path, bases):
                    missing.append((md, token))
            for f in hits:
                cited.setdefault(f, set()).add(md)
    return cited, missing


def _in_benchmarks(root: Path, path: str, bases: set[str]) -> bool:
    """Whether ``path`` names a place under benchmarks/: its first folder is one there, read
    from one of ``bases`` (``cpu/x.json`` in the notes, ``runs/x.json`` in paper/RESULTS.md);
    other paths (``scripts/x.py``, an output a command would write elsewhere) are not
    benchmarks files."""
    first = path.split("/")[0]
    # ``../shared/paper/...`` (the paper, beside the checkout) is not a benchmarks file, and
    # whether it exists depends on where the clone sits.
    return first != ".." and any(
        (b + first).startswith("benchmarks") and (root / (b + first)).is_dir() for b in bases)


@pytest.fixture(scope="module")
def tree() -> tuple[list[str], dict[str, set[str]], list[tuple[str, str]]]:
    files = tracked()
    return (files, *citations(files))


def test_every_benchmark_json_is_cited_by_a_markdown(tree):
    files, cited, _ = tree
    loose = [f for f in files if f.startswith("benchmarks/") and f.endswith(".json")
             and f not in cited]
    assert not loose, (f"{len(loose)} JSON files under benchmarks/ are cited by no markdown "
                       "there nor the README: cite each in the note or table that uses it, or "
                       "git rm it (history keeps it):\n" + "\n".join(loose))


def test_every_benchmarks_path_a_markdown_cites_exists(tree):
    _, _, missing = tree
    assert not missing, ("markdown files cite benchmarks files that do not exist:\n"
                         + "\n".join(f"{md}: {path}" for md, path in missing))


def test_the_checks_can_fail(tmp_path):
    # A run no markdown names is loose; a file a note names but the tree lacks is missing.
    files = ["benchmarks/NOTES.md", "benchmarks/cpu/a.json", "benchmarks/cpu/b.json",
             "benchmarks/rl/runs/r1/report.json"]
    for f in files:
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f).write_text("{}")
    (tmp_path / files[0]).write_text("`cpu/a.json`, `benchmarks/cpu/gone.json` and "
                                     "`benchmarks/rl/runs/r1/`, all in `benchmarks/cpu/`\n")
    cited, missing = citations(files, tmp_path)
    assert set(cited) == {"benchmarks/cpu/a.json", "benchmarks/rl/runs/r1/report.json"}
    assert missing == [("benchmarks/NOTES.md", "benchmarks/cpu/gone.json")]


def test_the_citation_rules_can_fail():
    # A pattern matches what it says and no more; a group folder cites none of its files.
    assert pattern_regex("cpu/omni_push_box_<A|B>_mujoco[_seed3000].json").match(
        "cpu/omni_push_box_B_mujoco_seed3000.json")
    assert not pattern_regex("cpu/omni_push_box_<A|B>_mujoco.json").match(
        "cpu/omni_push_box_C_mujoco.json")
    assert pattern_regex("k{192,144}_s*.json").match("k144_s100.json")
    assert list(tokens("see `benchmarks/cpu/a.json`, `git show 8662b04:benchmarks/cpu/b.json`"
                       " and </body>")) == ["benchmarks/cpu/a.json"]
