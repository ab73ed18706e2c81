"""The README's examples run: every command line and Python block it shows, found in its text.

tests/readme_examples.py parses the README and plans each example (what it needs, whether it
is slow, shrunk or skipped by design, and why). Here each runs in a fresh copy of the
repository (no ``runs/``, no ``.venv``), commands with this interpreter in place of
``.venv/bin/python``; a command must exit with the status the README gives it (0 unless a
comment above it says otherwise) and leave its ``--out``, a Python block must run without an
exception. An example first runs the earlier ones it needs, so any selection of
these tests (``-m "not slow"``, ``-k``) works.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.readme_examples import PYTHONS, ROOT, Example, chains, examples

EXAMPLES = examples()
CHAINS = chains(EXAMPLES)
_IGNORED = shutil.ignore_patterns(".git", ".venv", "runs", "__pycache__", ".pytest_cache",
                                  ".ruff_cache", ".hypothesis", "*.egg-info", "*.db")


class Runner:
    """Runs examples in one working copy, each once, the examples it needs first."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self.namespace: dict = {"__name__": "__readme__"}
        self.done: dict[int, str] = {}  # index -> "" (ok) or what failed

    def run(self, index: int) -> None:
        for need in EXAMPLES[index].needs:
            if need not in self.done:
                self.run(need)
            if self.done[need]:
                pytest.fail(f"needs {EXAMPLES[need].label}, which failed: {self.done[need]}")
        if index in self.done:
            if self.done[index]:
                pytest.fail(self.done[index])
            return
        self.done[index] = "did not finish"
        example = EXAMPLES[index]
        if example.same_as is not None:
            self.done[index] = self._repeated(example)
        else:
            self.done[index] = (self._python(example) if example.kind == "python"
                                else self._command(example))
        if self.done[index]:
            pytest.fail(self.done[index])

    def _command(self, example: Example) -> str:
        if example.argv[0] not in PYTHONS:
            return (f"README line {example.line}: {example.argv[0]!r} is not a Python command; "
                    "tests/readme_examples.py knows no way to run it")
        env = {**os.environ, "MPLBACKEND": "Agg", **dict(example.env)}
        proc = subprocess.run([sys.executable, *example.argv[1:]], cwd=self.workdir, env=env,
                              capture_output=True, text=True, timeout=1200)
        if proc.returncode != example.exit_status:
            tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-15:])
            return (f"{example.text}: exit status {proc.returncode}, the README says "
                    f"{example.exit_status}\n{tail}")
        if example.exit_status == 2:  # bad input: nothing may be written
            written = [out for out in example.outputs if (self.workdir / out).exists()]
            return f"{example.text}: bad input, yet wrote {written}" if written else ""
        missing = [out for out in example.outputs if not _written(self.workdir / out)]
        return f"{example.text}: wrote nothing at {missing}" if missing else ""

    def _repeated(self, example: Example) -> str:
        """An earlier example's command again: its result, then this one's outputs."""
        earlier = example.same_as
        if earlier not in self.done:
            self.run(earlier)
        if self.done[earlier]:
            return f"the same command as {EXAMPLES[earlier].label}, which failed"
        missing = [out for out in example.outputs if not _written(self.workdir / out)]
        return f"{example.text}: wrote nothing at {missing}" if missing else ""

    def _python(self, example: Example) -> str:
        here = Path.cwd()
        os.chdir(self.workdir)
        try:
            exec(compile(example.text, f"README.md, block at line {example.line}", "exec"),
                 self.namespace)
        except Exception as exc:  # any failure of the snippet is the finding
            return f"Python block at README line {example.line}: {type(exc).__name__}: {exc}"
        finally:
            os.chdir(here)
        return ""


def _written(path: Path) -> bool:
    return path.is_file() or (path.is_dir() and any(path.iterdir()))


@pytest.fixture(scope="session")
def runner(tmp_path_factory) -> Runner:
    workdir = tmp_path_factory.mktemp("readme") / "repo"
    shutil.copytree(ROOT, workdir, ignore=_IGNORED)
    return Runner(workdir)


def _param(index: int, example: Example):
    # One chain of examples (what needs what) in one worker process under pytest-xdist: its
    # examples share a working copy; independent chains run side by side.
    marks = [pytest.mark.xdist_group(f"readme-{CHAINS[index]}")]
    if example.slow:
        marks.append(pytest.mark.slow)
    if example.skip:
        marks.append(pytest.mark.skip(reason=example.skip))
    return pytest.param(index, marks=marks, id=example.label)


@pytest.mark.parametrize("index", [_param(i, e) for i, e in enumerate(EXAMPLES)])
def test_readme_example_runs(runner, index):
    runner.run(index)


def test_the_readme_examples_are_found():
    """The parser sees the README's commands and snippets (a format change cannot hide them)."""
    commands = [e for e in EXAMPLES if e.kind == "shell"]
    assert sum(e.kind == "python" for e in EXAMPLES) >= 2
    assert any(e.argv[1:3] == ("-m", "executor") and "run" in e.argv for e in commands)
    assert any(e.argv[1:3] == ("-m", "scenarios") for e in commands)
    assert any(e.written.startswith("make ") and e.argv[0] in PYTHONS for e in commands)
    assert all(e.skip or e.argv[0] in PYTHONS for e in commands), [
        e.text for e in commands if not e.skip and e.argv[0] not in PYTHONS]


def test_a_new_readme_is_planned_without_changes_to_the_test(tmp_path):
    """Commands added to a README are found, shrunk, marked and ordered by what they read."""
    readme = tmp_path / "README.md"
    readme.write_text("""Intro.

```bash
make run   # the quick start
# a comment line
.venv/bin/python -m scenarios demos --scenario shaking --out runs/d
.venv/bin/python -m executor run runs/d \\
    --out runs/r
.venv/bin/python -m scenarios msa-table --samples 50 --execute 10 --out runs/m
```

```python
x = 1
```

```
not a command
```

```python
y = x + 1
```
""")
    found = examples(readme)
    assert [e.written or e.text for e in found][:1] == ["make run"]
    assert found[0].argv[1:4] == ("-m", "executor", "run") and found[0].slow
    demos, learn, full, reduced, first, second = found[1:]
    assert not demos.slow and demos.outputs == ("runs/d",)
    assert learn.argv[-2:] == ("--out", "runs/r") and learn.slow and learn.needs == (1,)
    assert "skipped by design" in full.skip and full.outputs == ()
    assert reduced.argv[reduced.argv.index("--execute") + 1] == "1" and not reduced.skip
    assert reduced.argv[reduced.argv.index("--samples") + 1] == "50"
    assert (first.kind, second.kind, second.needs) == ("python", "python", (found.index(first),))
    # A command shown again (as written, or with an option at its default) runs once and is
    # checked twice; after an example that rewrote what it reads it runs again.
    again = tmp_path / "AGAIN.md"
    again.write_text("""```bash
.venv/bin/python -m executor track plans/circle.csv --out runs/c
.venv/bin/python -m scenarios render runs/c --out runs/c.gif
.venv/bin/python -m scenarios render runs/c --out runs/c.gif
.venv/bin/python -m executor track plans/table_touch.csv --out runs/c
.venv/bin/python -m scenarios render runs/c --out runs/c.gif
.venv/bin/python -m scenarios quickstart --out runs/quickstart
.venv/bin/python -m scenarios quickstart
.venv/bin/python -m scenarios quickstart --out runs/q2
```
""")
    found = examples(again)
    assert [e.same_as for e in found] == [None, None, 1, None, None, None, 5, None]
    assert [e.needs for e in found] == [(), (0,), (0,), (), (0, 3), (), (), ()]
    assert chains(found) == [0, 0, 0, 0, 0, 5, 5, 7]
