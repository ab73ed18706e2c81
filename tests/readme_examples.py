"""The README's examples, found in its text: every shell command line and Python block.

Used by tests/test_readme.py. Nothing here lists the README's commands; they are parsed from
its fenced code blocks, so a command added to the README is tested with no change here:

- ``bash``/``sh``/``shell``/``console`` blocks give one example per command line (backslash
  continuations joined, ``#`` comments dropped; a comment line just above a command that says
  "exit status N" makes N its expected exit status, 0 otherwise); ``make TARGET`` gives the
  recipe lines of the target as ``make -n`` prints them, so ``make run`` is tested as what it
  runs;
- ``python`` blocks are one example each, run in order in one namespace ("continuing the
  example above").

How an example is run follows from what it is (:func:`plan`):

- a Python command (``.venv/bin/python``, ``python``) runs with the test's interpreter in a
  fresh copy of the repository, after the earlier examples that write what it reads (a path
  under an earlier ``--out``);
- an example that executes plans on the simulated arm (``python -m executor``, the
  ``scenarios`` commands of :data:`SLOW_COMMANDS`, ``--execute``, Python calling
  ``execute(``) is marked slow: ``make test`` runs it, ``pytest -m "not slow"`` leaves it out;
- size options that make a command take minutes are shrunk (:data:`SHRINK`); the full-size
  command is then listed as skipped by design, with the reason, beside the shrunk one;
- ``pytest`` itself (``make test``) is skipped by design: it is the suite running this;
- a command that is an earlier one again (the same arguments once parsed, e.g. a ``make``
  recipe line and the same command shown later with its default ``--out``) is not run twice:
  its test checks the earlier run's result and its own outputs (:func:`_same_command`).

Examples linked by what they need or repeat form one chain (:func:`chains`); chains are
independent, so the suite may run them in different worker processes.
"""

from __future__ import annotations

import ast
import re
import shlex
import subprocess
from dataclasses import dataclass, field, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SHELL_LANGUAGES = ("bash", "sh", "shell", "console")
PYTHONS = (".venv/bin/python", "python", "python3")
#: Size options shrunk for the test: (value, why the full size is not run here).
SHRINK = {
    "--execute": (1, "each executed rollout is a run of several seconds on the simulated arm"),
    "--trials": (2, "each tuning trial executes the plan on the simulated arm"),
}
#: ``python -m scenarios`` commands that execute plans on the simulated arm or repeat a learning
#: experiment many times (each takes ten seconds or more).
SLOW_COMMANDS = ("batch", "tune", "render", "reps", "msa-table", "targeting")
#: Executed REPS (``reps --execute``) runs the paper's Fig. 16 setup on the simulated arm, over an
#: hour of computing; the test runs the same command on the smallest learning problem.
EXECUTED_REPS_SIZES = {"--updates": "1", "--samples": "4", "--repetitions": "1"}
_EXIT_STATUS = re.compile(r"exit status (\d)")
_FENCE = re.compile(r"^```([\w+-]*)[^\n]*\n(.*?)^```", re.S | re.M)


@dataclass(frozen=True)
class Example:
    """One README example: a command line or a Python block.

    Attributes
    ----------
    kind : {"shell", "python"}
    text : str
        The command as run (a recipe line for a ``make`` target), or the code.
    line : int
        Line of the README where its block starts.
    written : str
        The command as the README writes it (``make run``).
    argv, env : for shell examples, the command and its leading ``VAR=value`` assignments.
    slow : bool
        Executes plans on the simulated arm.
    skip : str
        Why it is not run ("" when it is).
    outputs : tuple of str
        Paths it writes (its ``--out``), checked after it runs (not for bad input, status 2,
        where nothing may be written).
    exit_status : int
        The exit status the README says the command ends with (0 unless it says otherwise).
    needs : tuple of int
        Indices of earlier examples that write what it reads.
    same_as : int or None
        Index of an earlier example that is the same command (run once, checked twice).
    """

    kind: str
    text: str
    line: int
    written: str = ""
    argv: tuple[str, ...] = ()
    env: tuple[tuple[str, str], ...] = ()
    slow: bool = False
    skip: str = ""
    outputs: tuple[str, ...] = ()
    needs: tuple[int, ...] = field(default=())
    exit_status: int = 0
    same_as: int | None = None

    @property
    def label(self) -> str:
        """A short test id: the README line and the command."""
        text = " ".join(self.text.split())
        for noise in ("MPLBACKEND=Agg ", ".venv/bin/python -m ", "  (reduced sizes)"):
            text = text.replace(noise, "")
        if self.written and self.written != self.text:
            text = f"{self.written} -> {text}"
        tag = "full size, " if "full size" in self.skip else (
            "reduced, " if "(reduced sizes)" in self.text else "")
        return f"L{self.line} {tag}{text[:80]}"


def code_blocks(text: str) -> list[tuple[str, str, int]]:
    """``(language, code, line)`` of every fenced block of ``text``."""
    return [(m.group(1).lower(), m.group(2), text.count("\n", 0, m.start()) + 1)
            for m in _FENCE.finditer(text)]


def examples(readme: Path = README) -> list[Example]:
    """Every example of ``readme`` in order, planned (:func:`plan`)."""
    found: list[Example] = []
    for language, code, line in code_blocks(readme.read_text()):
        if language in SHELL_LANGUAGES:
            for text, status in command_lines(code):
                found += [replace(_shell(recipe, line, text), exit_status=status)
                          for recipe in _expand_make(text)]
        elif language == "python":
            found.append(Example("python", code, line))
    return plan(found)


def command_lines(code: str) -> list[tuple[str, int]]:
    """The command lines of a shell block with their expected exit status.

    Continuations are joined, comments and blanks dropped; a comment line right above a command
    that says "exit status N" sets N (0 otherwise).
    """
    lines, status = [], 0
    for text in code.replace("\\\n", " ").splitlines():
        if text.lstrip().startswith("#"):
            said = _EXIT_STATUS.search(text)
            status = int(said.group(1)) if said else status
            continue
        words = shlex.split(text, comments=True)
        if words:
            lines.append((shlex.join(words), status))
        status = 0
    return lines


def _expand_make(text: str) -> list[str]:
    words = shlex.split(text)
    if words[0] != "make":
        return [text]
    # -n prints the recipe without running it; -o keeps make from reinstalling the venv or
    # installing the virtual display (machine setup, not a project command).
    recipe = subprocess.run(["make", "-s", "-n", "-o", ".venv/.installed",
                             "-o", "/usr/bin/xvfb-run", *words[1:]],
                            cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [line for line in recipe.splitlines() if line.strip()]


def _shell(text: str, line: int, written: str) -> Example:
    words = shlex.split(text)
    env = []
    while words and re.fullmatch(r"[A-Za-z_]\w*=.*", words[0]):
        env.append(tuple(words.pop(0).split("=", 1)))
    return Example("shell", text, line, written=written, argv=tuple(words), env=tuple(env))


def plan(found: list[Example]) -> list[Example]:
    """Decide how each example runs: slow, shrunk or skipped, its outputs and what it needs."""
    planned: list[Example] = []
    for example in found:
        if example.kind == "python":
            earlier = tuple(i for i, e in enumerate(planned) if e.kind == "python")
            needs = earlier + _writers_of(_python_paths(example.text), planned)
            planned.append(replace(example, needs=needs,
                                   slow=bool(re.search(r"\bexecute\(", example.text))))
            continue
        argv = example.argv
        if argv[0] == "cp" and example.written.startswith("make "):
            planned.append(replace(example, skip="copies a figure just written into docs/ (a "
                                                 "step of the make target, not a project "
                                                 "command)"))
            continue
        if argv[0] not in PYTHONS:
            planned.append(example)  # test_readme refuses it: it knows no way to run it
            continue
        module = argv[2] if len(argv) > 2 and argv[1] == "-m" else ""
        if module == "pytest":
            planned.append(replace(example, skip="pytest is the suite running this test "
                                                 "(make test); running it here would recurse"))
            continue
        command = argv[3] if len(argv) > 3 else ""
        slow = (module == "executor" or (module == "scenarios" and command in SLOW_COMMANDS)
                or "--execute" in argv)
        outputs = tuple(argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--out")
        needs = _writers_of([a for a in argv[1:] if a not in outputs], planned)
        ready = replace(example, slow=slow, outputs=outputs, needs=needs)
        shrunk, why = _shrink(argv)
        if command == "reps" and "--execute" in argv:
            shrunk, why = _sized(shrunk, EXECUTED_REPS_SIZES), (
                "the executed Fig. 16 setup runs thousands of executions (over an hour)")
        if shrunk != argv:
            planned.append(replace(ready, outputs=(), skip=f"skipped by design at full size: "
                                                           f"{why}; run with reduced sizes"))
            ready = replace(ready, argv=shrunk, text=f"{shlex.join(shrunk)}  (reduced sizes)",
                            written="")
        # The same command again, unless an example between the two rewrote what it reads.
        same = [i for i, e in enumerate(planned) if e.kind == "shell" and not e.skip
                and e.same_as is None and _same_command(e, ready)
                and all(n < i or planned[n].same_as is not None for n in ready.needs)]
        planned.append(replace(ready, same_as=same[0]) if same else ready)
    return planned


def _same_command(a: Example, b: Example) -> bool:
    """Whether ``a`` and ``b`` run the same command: equal environments (the test always sets
    ``MPLBACKEND=Agg``) and equal argument lists, or, for ``python -m scenarios``, equal
    arguments once parsed (an option written out at its default is the same command)."""
    def env(e: Example) -> dict[str, str]:
        return {"MPLBACKEND": "Agg", **dict(e.env)}

    if env(a) != env(b) or a.exit_status != b.exit_status or a.argv[0] != b.argv[0]:
        return False
    if a.argv == b.argv:
        return True
    if not all(e.argv[1:3] == ("-m", "scenarios") for e in (a, b)):
        return False
    from scenarios.cli.app import build_parser

    parser = build_parser()
    try:
        return vars(parser.parse_args(a.argv[3:])) == vars(parser.parse_args(b.argv[3:]))
    except SystemExit:  # bad input: compared as written only
        return False


def chains(found: list[Example]) -> list[int]:
    """For each example, the index of the first example of its chain: the examples linked to it
    by ``needs`` or ``same_as``, directly or through others."""
    root = list(range(len(found)))

    def find(i: int) -> int:
        while root[i] != i:
            i = root[i]
        return i

    for i, example in enumerate(found):
        links = example.needs + (() if example.same_as is None else (example.same_as,))
        for j in links:
            a, b = sorted((find(i), find(j)))
            root[b] = a
    return [find(i) for i in range(len(found))]


def _shrink(argv: tuple[str, ...]) -> tuple[tuple[str, ...], str]:
    words, reasons = list(argv), []
    for i, word in enumerate(words[:-1]):
        if word in SHRINK and words[i + 1].isdigit():
            small, why = SHRINK[word]
            if int(words[i + 1]) > small:
                reasons.append(f"{word} {words[i + 1]} takes minutes ({why})")
                words[i + 1] = str(small)
    return tuple(words), "; ".join(reasons)


def _sized(argv: tuple[str, ...], sizes: dict[str, str]) -> tuple[str, ...]:
    """``argv`` with each option of ``sizes`` set to its value (added when absent)."""
    words = list(argv)
    for option, value in sizes.items():
        if option in words[:-1]:
            words[words.index(option) + 1] = value
        else:
            words += [option, value]
    return tuple(words)


def _python_paths(code: str) -> list[str]:
    return [node.value for node in ast.walk(ast.parse(code))
            if isinstance(node, ast.Constant) and isinstance(node.value, str)]


def _writers_of(arguments: list[str], earlier: list[Example]) -> tuple[int, ...]:
    """Indices of the earlier examples whose outputs hold one of ``arguments`` (paths)."""
    needs = []
    for argument in arguments:
        for i, example in enumerate(earlier):
            if any(argument == out or argument.startswith(out.rstrip("/") + "/")
                   for out in example.outputs) and i not in needs:
                needs.append(i)
    return tuple(sorted(needs))
