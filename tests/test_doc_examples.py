"""Every Python example of README.md and docs/*.md runs as written.

The ```python blocks of one file run in order in one namespace (a later
block may use what an earlier one defined), in a temporary working folder.
A block preceded by the line ``<!-- doc-examples: not run (why) -->`` is
skipped; the reason is required. The namespace's ``__name__`` is
``"__main__"``, as in a script: a block's ``if __name__ == "__main__":``
body runs. A block that starts planning workers (``PlanPool(``,
``plan_many(``) must also run verbatim saved alone as a script, since the
spawned workers import the script (the guard is what lets them).
"""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\s*$")
NOT_RUN = re.compile(r"^<!-- doc-examples: not run \((.+)\) -->$")


@dataclass(frozen=True)
class Block:
    """A fenced code block: its language, first line of code (1-based), code, skip reason."""

    language: str
    line: int
    code: str
    not_run: str | None


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file, in order."""
    lines = path.read_text().splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        if j == len(lines):
            raise AssertionError(f"{path.name}:{i + 1}: unclosed code block")
        previous = lines[i - 1].strip() if i else ""
        reason = NOT_RUN.match(previous)
        out.append(
            Block(m.group(1), i + 2, "\n".join(lines[i + 1 : j]), reason and reason.group(1))
        )
        i = j + 1
    return out


def run_examples(path: Path) -> int:
    """Run the Python blocks of ``path`` in order, in one namespace; the number run."""
    namespace: dict[str, object] = {"__name__": "__main__"}
    ran = 0
    for block in blocks(path):
        if block.language != "python" or block.not_run:
            continue
        # Compiled with the document's line numbers, so a traceback points into it.
        code = compile("\n" * (block.line - 1) + block.code, str(path), "exec")
        exec(code, namespace)
        ran += 1
    return ran


WITH_EXAMPLES = [p for p in DOCUMENTS if any(b.language == "python" for b in blocks(p))]


def test_the_readme_and_the_planning_guide_have_examples() -> None:
    assert {ROOT / "README.md", ROOT / "docs" / "planning.md"} <= set(WITH_EXAMPLES)


@pytest.mark.parametrize("path", WITH_EXAMPLES, ids=[p.name for p in WITH_EXAMPLES])
def test_python_examples_run(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # examples that write files write them here
    skipped = [b for b in blocks(path) if b.language == "python" and b.not_run]
    assert run_examples(path) + len(skipped) == sum(b.language == "python" for b in blocks(path))


def test_a_failing_example_fails_with_its_line_and_a_marked_one_is_skipped(
    tmp_path: Path,
) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text(
        "# A document\n\n```python\nx = 1\n```\n\n"
        "<!-- doc-examples: not run (a sketch) -->\n```python\nundefined_name\n```\n\n"
        "```sh\nnot python\n```\n\n```python\nassert x == 1\nassert x == 2\n```\n"
    )
    with pytest.raises(AssertionError) as info:
        run_examples(doc)
    frames = [f for f in info.traceback if str(f.path) == str(doc)]
    assert frames and frames[-1].lineno + 1 == 18  # the second assert, line 18 of doc.md
    assert [b.not_run for b in blocks(doc)] == [None, "a sketch", None, None]


STARTS_WORKERS = re.compile(r"\b(PlanPool|plan_many)\(")
WORKER_BLOCKS = [
    (path, block)
    for path in WITH_EXAMPLES
    for block in blocks(path)
    if block.language == "python" and not block.not_run and STARTS_WORKERS.search(block.code)
]


def test_the_plan_many_example_is_among_the_scripts() -> None:
    assert any(p.name == "planning.md" for p, _ in WORKER_BLOCKS)


@pytest.mark.parametrize(
    ("path", "block"), WORKER_BLOCKS, ids=[f"{p.name}:{b.line}" for p, b in WORKER_BLOCKS]
)
def test_an_example_that_starts_workers_runs_saved_as_a_script(
    path: Path, block: Block, tmp_path: Path
) -> None:
    """Without the main guard each spawned worker re-ran the script and died starting."""
    script = tmp_path / "example.py"
    script.write_text(block.code + "\n")
    done = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, f"{path.name}:{block.line}:\n{done.stderr[-3000:]}"
