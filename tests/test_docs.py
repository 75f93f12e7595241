"""The repository stands on its own: no file points outside it, and cited doc sections exist."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import ROOT

# Built from pieces so that this file does not match itself.
FORBIDDEN = ("../" + "shared", "/work/" + "shared", "REFERENCE" + ".md")
SKIP_DIRS = {".git", ".venv", "build", "__pycache__", ".pytest_cache", ".ruff_cache"}
#: The commands' output folders (.gitignore's /report/, /runs/, /out/): skipped at the root only, so
#: that the test folder tests/riders/report/ is read.
OUTPUT_DIRS = {"report", "runs", "out"}


def _project_files() -> list[Path]:
    """Tracked files (``git ls-files``), or every file outside build folders without git."""
    if shutil.which("git") and (ROOT / ".git").exists():
        out = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, text=True
        ).stdout
        return [ROOT / p for p in out.split("\0") if p and (ROOT / p).is_file()]
    files = []
    for dirpath, dirnames, filenames in os.walk(ROOT):
        skip = SKIP_DIRS | OUTPUT_DIRS if Path(dirpath) == ROOT else SKIP_DIRS
        dirnames[:] = [d for d in dirnames if d not in skip and not d.endswith(".egg-info")]
        files += [Path(dirpath) / f for f in filenames]
    return files


@pytest.fixture(scope="module")
def texts() -> dict[str, str]:
    out = {}
    for path in _project_files():
        data = path.read_bytes()
        if b"\0" in data:  # binary (npz, png)
            continue
        out[path.relative_to(ROOT).as_posix()] = data.decode("utf-8", errors="replace")
    assert "docs/reference.md" in out and "README.md" in out
    return out


def test_no_file_points_outside_the_repository(texts):
    hits = [
        f"{name}:{text[: text.find(word)].count(chr(10)) + 1}: {word}"
        for name, text in texts.items()
        for word in FORBIDDEN
        if word in text
    ]
    assert not hits, "files point outside the repository: " + "; ".join(hits)


def test_cited_reference_sections_exist(texts):
    """Every ``docs/reference.md, "Section"`` citation names a heading of docs/reference.md."""
    headings = [
        line.lstrip("#").strip() for line in texts["docs/reference.md"].splitlines() if line.startswith("#")
    ]
    cite = re.compile(r"docs/reference\.md`?,?\s*\"([^\"]+)\"")
    cited = {
        (name, m.group(1))
        for name, text in texts.items()
        if name != "tests/test_docs.py"
        for m in cite.finditer(text)
    }
    assert len(cited) >= 5  # the code does cite sections
    missing = [(n, s) for n, s in cited if not any(h.startswith(s) for h in headings)]
    assert not missing, f"cited sections missing from docs/reference.md: {missing}"


def test_readme_commands_use_the_venv(texts):
    """Every shell command in the README runs in a fresh shell: the venv's python, never a bare one."""
    blocks = re.findall(r"```bash\n(.*?)```", texts["README.md"], flags=re.S)
    commands = [
        part.strip()
        for block in blocks
        for line in block.splitlines()
        for part in line.split("#")[0].split("&&")
        if part.strip()
    ]
    assert len(commands) >= 5
    commands += re.findall(r"`(python [^`]*)`", texts["README.md"])  # inline python commands too
    bare = [c for c in commands if re.match(r"(python|pip|pytest)\b", c)]
    assert not bare, f"README commands that need an activated venv: {bare}"
    # ... and nothing the README runs writes into the repository root.
    for c in commands:
        for arg in c.split()[1:]:
            if re.search(r"\.(csv|json|npz)$", arg):
                assert "/" in arg, f"README command writes {arg} into the repository root: {c}"


def test_compare_writes_outside_the_report_folder_by_default(capsys):
    """``eval/compare.py``'s default output is not inside ``report/``, which the report replaces."""
    from riders.cli.compare import main

    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "default out/compare" in text and "default report" not in text


def test_readme_quick_look_python_runs_as_written(texts, tmp_path):
    """The Quick look's Python lines run in a fresh interpreter and write only under out/."""
    readme = texts["README.md"]
    block = re.search(r"```python\n(.*?)```", readme[readme.index("## Quick look") :], flags=re.S).group(1)
    proc = subprocess.run(
        [sys.executable, "-c", block], cwd=tmp_path, capture_output=True, text=True, timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert abs(float(proc.stdout.split()[0]) - 5.8267) < 5e-5  # the weave speed the comment promises
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == [
        "out",
        "out/run252.csv",
    ]


def test_reference_sign_claim_holds():
    """docs/reference.md, "Conventions": Table 3's gains stabilise with T = +K y, none with -K y."""
    from bikegym import Bicycle
    from riders import paper
    from riders.loop import closed_loop_eigenvalues

    bike = Bicycle.schwab2013()
    for sign, stable in ((1.0, 15), (-1.0, 0)):
        n = sum(
            closed_loop_eigenvalues(bike, paper.RUN_SPEEDS[r],
                                    {k: sign * g for k, g in paper.table3_gains(r).items()})[0].real < 0
            for r in paper.RUN_IDS
        )  # fmt: skip
        assert n == stable, (sign, n)


def _doc_names(texts: dict[str, str]) -> list[str]:
    return [n for n in texts if n == "README.md" or (n.startswith("docs/") and n.endswith(".md"))]


def test_readme_is_short(texts):
    """The README is a front page (at most about 100 lines); measured numbers live in docs/."""
    n = texts["README.md"].count("\n")
    assert n <= 110, f"README.md has {n} lines; move detail into docs/"


def test_relative_links_resolve(texts):
    """Every relative Markdown link and image in the README and docs/ names a file that exists."""
    link = re.compile(r"\]\(([^)\s]+)\)")
    missing = []
    for name in _doc_names(texts):
        base = (ROOT / name).parent
        for target in link.findall(texts[name]):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue  # a web address or an anchor in the same page
            path = target.split("#", 1)[0]
            if not (base / path).exists():
                missing.append(f"{name}: {target}")
    assert not missing, "links to missing files: " + "; ".join(missing)


def test_docs_speak_to_users(texts):
    """No doc names an issue number or a commit hash: the docs describe the package, not its history."""
    sha = r"(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}"  # hex with a letter and a digit
    pattern = re.compile(rf"\bissues? \d+|#\d+\b|\bcommit {sha}\b|`{sha}`", re.I)
    hits = [f"{n}: {m.group(0)}" for n in _doc_names(texts) for m in pattern.finditer(texts[n])]
    assert not hits, "docs that speak of issues or commits: " + "; ".join(hits)
