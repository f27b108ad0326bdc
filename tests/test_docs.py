"""The docs tested like code (issue 35): every `hebbx` command written in README.md and
docs/*.md names a command that exists and only flags it takes (checked against the CLI's own
definition, so renaming a flag fails here until the docs follow); the read-only commands on
the published store run as written; every relative link and every repository path quoted
in the docs exists."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from hebbx.cli import app

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# a command's shape in the docs: placeholders (SPEC, [--all], ...) and shell glue end it
PLACEHOLDER = re.compile(r"^(\[.*|\.\.\.|[A-Z][A-Z0-9_:=/.-]*|<.*>|\$.*|\|.*|#.*|&&|>|2>&1)$")
# run for real: commands that write nothing, on the published store (or on none)
READ_ONLY = {"ls", "plan", "check", "kernels", "report", "stats", "study", "--version"}
STORELESS = {"plan", "kernels", "--version"}


def _command_lines() -> list[tuple[str, str]]:
    """(page, command text) of every `hebbx ...` in inline code and in code blocks."""
    found = []
    for page in PAGES:
        text = page.read_text()
        blocks = re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S)
        lines = [ln for block in blocks for ln in block.splitlines()]
        inline = re.findall(r"`([^`\n]+)`", re.sub(r"```.*?```", "", text, flags=re.S))
        for line in lines + inline:
            line = line.strip()
            match = re.match(r"^(?:\.venv/bin/)?hebbx(\s.*)?$", line.split("#")[0].strip())
            if match:
                found.append((page.name, line.split("  #")[0].split(" # ")[0].strip()))
    return found


def _split(command: str) -> list[str]:
    try:
        return shlex.split(command)
    except ValueError:  # a line continued on the next (a trailing backslash)
        return command.split()


def _words(command: str) -> list[str]:
    """The words of a documented command up to its first placeholder or shell glue."""
    words = _split(command)[1:]  # hebbx
    out = []
    for word in words:
        if PLACEHOLDER.match(word):
            break
        out.append(word)
    return out


def _is_group(command) -> bool:
    return hasattr(command, "list_commands")  # typer's (vendored) click group


def _resolve(words: list[str]):
    """The click command the words name (group by group) and the words after it."""
    command = typer.main.get_command(app)
    rest = list(words)
    while _is_group(command) and rest and not rest[0].startswith("-"):
        context = command.context_class(command)
        command.list_commands(context)  # hebbx's groups load their commands lazily
        sub = command.get_command(context, rest[0])
        if sub is None:
            break
        command, rest = sub, rest[1:]
    return command, rest


def _flags(command) -> set[str]:
    return {opt for p in command.params for opt in (*p.opts, *p.secondary_opts)} | {"--help"}


COMMANDS = _command_lines()


def test_the_docs_name_many_commands():
    assert len(COMMANDS) > 80
    assert {page for page, _ in COMMANDS} >= {"README.md", "marl.md", "store.md"}


@pytest.mark.parametrize(("page", "command"), COMMANDS, ids=[f"{p}: {c}" for p, c in COMMANDS])
def test_a_documented_command_exists_with_the_flags_it_takes(page, command):
    words = _words(command)
    resolved, rest = _resolve(words)
    if words and not words[0].startswith("-"):
        assert resolved.name != "hebbx" or words[0] in ("--version", "--help"), (
            f"{page}: `{command}`: no command {words[0]!r}"
        )
        if _is_group(resolved) and rest and not rest[0].startswith("-"):
            pytest.fail(f"{page}: `{command}`: {resolved.name} has no command {rest[0]!r}")
    known = _flags(resolved) | ({"--version"} if resolved.name == "hebbx" else set())
    used = {w.split("=")[0] for w in rest if w.startswith("--")}
    unknown = sorted(used - known)
    assert not unknown, f"{page}: `{command}`: {resolved.name} takes no {', '.join(unknown)}"


def _runnable() -> list[tuple[str, str]]:
    out = []
    for page, command in COMMANDS:
        words = _words(command)
        if (
            words
            and words[0] in READ_ONLY
            and ("results/published" in words or words[0] in STORELESS)
            and not {"--readme", "--out"} & set(words)
            and len(words) == len(_split(command)) - 1  # nothing left to fill in
            and not command.endswith("\\")  # continued on the next line
            and (words[0] != "plan" or any(w.endswith(".toml") for w in words))  # not a mention
        ):
            out.append((page, command))
    return sorted(set(out))


@pytest.mark.parametrize(("page", "command"), _runnable(), ids=[c for _, c in _runnable()])
def test_a_read_only_command_on_the_published_store_runs_as_written(page, command, monkeypatch):
    monkeypatch.chdir(ROOT)
    result = CliRunner().invoke(app, _words(command))
    assert result.exit_code == 0, f"{page}: `{command}`:\n{result.output}"


def _links() -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if not re.match(r"^[a-z]+:", target) and not target.startswith("#"):
                out.append((str(page.relative_to(ROOT)), target.split("#")[0]))
    return out


@pytest.mark.parametrize(("page", "target"), _links(), ids=[f"{p}->{t}" for p, t in _links()])
def test_every_relative_link_leads_to_a_file(page, target):
    assert ((ROOT / page).parent / target).exists(), f"{page}: link to {target} leads nowhere"


def _quoted_paths() -> list[tuple[str, str]]:
    pattern = re.compile(
        r"`((?:experiments|hebbx|docs|benchmarks|tests)/[\w./-]+\.(?:py|toml|md))`"
    )
    out = set()
    for page in PAGES:
        for path in pattern.findall(page.read_text()):
            out.add((page.name, path))
    return sorted(out)


@pytest.mark.parametrize(("page", "path"), _quoted_paths(), ids=[p for _, p in _quoted_paths()])
def test_every_quoted_repository_path_exists(page, path):
    assert (ROOT / path).exists(), f"{page}: `{path}` does not exist"


# A number a page quotes from a command's output is marked beside it,
#   <!-- prints: `hebbx COMMAND ...` => TEXT -->
# and the command (read-only, on the published store) must print TEXT: change what it prints
# and the page fails here until it follows. A `plan` without --results prices the jobs as a
# fresh clone does (nothing stored under results/ at that profile): run on an empty store.
PRINTS = re.compile(r"<!-- prints: `(hebbx [^`]+)` => (.+?) -->")


def _printed() -> list[tuple[str, str, str]]:
    return sorted(
        (page.name, command, text.strip())
        for page in PAGES
        for command, text in PRINTS.findall(page.read_text())
    )


def test_the_docs_check_numbers_they_quote():
    assert len(_printed()) >= 5


@pytest.mark.parametrize(
    ("page", "command", "text"), _printed(), ids=[f"{p}: {t}" for p, _, t in _printed()]
)
def test_a_quoted_number_is_what_its_command_prints(page, command, text, monkeypatch, tmp_path):
    words = _split(command)[1:]
    if words[0] == "plan" and "--results" not in words:
        words += ["--results", str(tmp_path / "empty")]
    assert words[0] in READ_ONLY and ("results/published" in words or words[0] == "plan"), (
        f"{page}: `{command}`"
    )
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv("COLUMNS", "400")  # one line per row: the text is not wrapped apart
    result = CliRunner().invoke(app, words)
    assert result.exit_code == 0, f"{page}: `{command}`:\n{result.output}"
    printed = " ".join(result.output.split())
    assert " ".join(text.split()) in printed, f"{page}: `{command}` no longer prints {text!r}"
