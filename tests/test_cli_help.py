"""Every console script answers `--help`, and every hint the package gives a user names flags its command takes."""

import ast
import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SCRIPTS = sorted(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"])
# `safari-x --flag=...` or `safari-x --a.b ...` inside a string of the package (messages, docstrings, help)
HINT = re.compile(r"\b(safari-[a-z-]+)((?:[ \t]+(?:\\\n\s*)?--[A-Za-z_.]+(?:=\S*)?)+)")


def package_strings() -> list[tuple[str, str]]:
    """(file, text) of every string literal in the package, f-strings' literal parts included."""
    out = []
    for path in sorted((ROOT / "lerobot_safari").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                out.append((str(path.relative_to(ROOT)), node.value))
    return out


# A choice group's fields appear in --help once its type is chosen: the type a hint stands for when it names none.
GROUP_TYPES = {"env": "safari_fetch_pick_place", "robot": "so101_follower", "teleop": "so101_leader"}


def hints() -> list[tuple[str, str, tuple[str, ...], list[str]]]:
    """(where, command, selection, flags) of every hint a package string gives: the flags it tells a user to pass
    and the selection they live under (its --config_path and choice types, as the user's --help would show)."""
    found = []
    for where, text in package_strings():
        for command, flag_text in HINT.findall(text):
            flags = re.findall(r"--([A-Za-z_.]+)(?:=(\S*))?", flag_text)
            chosen = {
                name: value.strip("`'\".,;)")
                for name, value in flags
                if (name == "config_path" or name.endswith(".type"))
                and re.fullmatch(r"[\w./-]+", value.strip("`'\".,;)"))
            }
            for name, _ in flags:
                group = name.split(".")[0]
                if "." in name and group in GROUP_TYPES:
                    value = chosen.get(f"{group}.type", "")
                    chosen[f"{group}.type"] = (
                        value if re.fullmatch(r"[a-z0-9_]+", value) else GROUP_TYPES[group]
                    )
            selection = tuple(sorted(f"--{k}={v}" for k, v in chosen.items()))
            found.append((where, command, selection, [name for name, _ in flags]))
    return found


# Each (command, selection)'s --help through the command's entry point, all in one interpreter: one LeRobot import
# instead of one per command.
IN_PROCESS_HELPS = """
import contextlib, importlib, io, json, sys, tomllib
scripts = tomllib.load(open("pyproject.toml", "rb"))["project"]["scripts"]
out = {}
for command, selection in json.loads(sys.argv[1]):
    module, function = scripts[command].split(":")
    sys.argv = [command, *selection, "--help"]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            getattr(importlib.import_module(module), function)()
        except SystemExit:
            pass
    out[json.dumps([command, selection])] = stdout.getvalue() or "FAILED: " + stderr.getvalue()[-1000:]
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def helps() -> dict[tuple[str, tuple[str, ...]], str]:
    """The --help of every console script and of every selection a hint of the package runs under, each through
    the script's entry point as installed (`[project.scripts]`), all in one interpreter."""
    found = sorted({(c, s) for _, c, s, _ in hints() if c in SCRIPTS} | {(s, ()) for s in SCRIPTS})
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", IN_PROCESS_HELPS, json.dumps(found)], capture_output=True, text=True, env=env,
        cwd=ROOT,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = {}
    for key, text in json.loads(proc.stdout.strip().splitlines()[-1]).items():
        command, selection = json.loads(key)
        out[(command, tuple(selection))] = text
    return out


def test_every_console_script_answers_help(helps):
    assert len(SCRIPTS) >= 6
    for script in SCRIPTS:
        assert "usage:" in helps[(script, ())], f"{script} --help: {helps[(script, ())][-2000:]}"


def test_the_hint_finder_reads_a_hint_as_a_user_would(monkeypatch):
    text = "run `safari-calibrate --policy_path=... --env.perturb_steps=10` first, or safari-guard \\\n    --judge.path=J"
    monkeypatch.setattr(sys.modules[__name__], "package_strings", lambda: [("x.py", text)])
    assert [(c, s, f) for _, c, s, f in hints()] == [
        ("safari-calibrate", ("--env.type=safari_fetch_pick_place",), ["policy_path", "env.perturb_steps"]),
        ("safari-guard", (), ["judge.path"]),
    ]


def path_flags(script: str) -> set[str]:
    """The `--<field>.path` flags LeRobot's parser takes for a command (its config's `__get_path_fields__`)."""
    import importlib
    import inspect

    entry = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"][script]
    module = importlib.import_module(entry.split(":")[0])
    fields = set()
    for _, cls in inspect.getmembers(module, inspect.isclass):
        if cls.__module__ == module.__name__ and hasattr(cls, "__get_path_fields__"):
            fields |= set(cls.__get_path_fields__())
    return {f"{name}.path" for name in fields}


def accepted_flags(help_text: str) -> set[str]:
    """The flags a --help lists as options (its usage and its option lines), not words of its help texts."""
    return set(re.findall(r"\[--([\w.]+)", help_text)) | set(re.findall(r"(?m)^  --([\w.]+)", help_text))


def test_accepted_flags_are_the_options_not_the_help_texts():
    text = (
        "usage: x [-h] [--a.b str]\n\noptions:\n  --c int     see --d.e and\n                        --f.g\n"
    )
    assert accepted_flags(text) == {"a.b", "c"}


def test_every_hint_names_a_flag_its_command_accepts(helps):
    found = hints()
    assert len(found) > 10  # the package does give hints: the finder finds them
    unknown = sorted(
        {
            (where, command, flag)
            for where, command, selection, flags in found
            for flag in flags
            if command not in SCRIPTS
            or flag not in accepted_flags(helps[(command, selection)]) | path_flags(command)
        }
    )
    assert unknown == []
