"""Every command a shipped unit runs parses with the real CLI parsers (after systemd's substitutions).

A unit naming a flag the CLI lacks, or missing a required one, would start, exit 2 and
restart in a loop; this test fails instead.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from learner.cli import LOOP_COMMANDS
from learner.cli.app import build_parser
from rt_loop.daemon.main import _parser as loop_parser

REPO = Path(__file__).resolve().parents[2]
SYSTEMD = REPO / "systemd"
UNITS = sorted(SYSTEMD.glob("*.service"))
COMMAND_KEYS = ("ExecStartPre", "ExecStart", "ExecStartPost", "ExecReload", "ExecStop", "ExecStopPost")
INSTANCE = "example-campaign"
SPECIFIERS = {
    "i": INSTANCE,
    "I": INSTANCE,
    "h": "/var/lib/lgpc",
    "S": "/var/lib",
    "C": "/var/cache",
    "L": "/var/log",
    "t": "/run",
    "E": "/etc",
    "u": "lgpc",
    "U": "990",
    "H": "rig-pc",
    "%": "%",
}


def _entries(path: Path) -> list[tuple[str, str]]:
    """(key, value) of the [Service] section in order, continuation lines joined, comments dropped."""
    entries: list[tuple[str, str]] = []
    section = ""
    pending = ""
    for raw in path.read_text().splitlines():
        line = pending + raw.strip()
        pending = ""
        if line.endswith("\\"):
            pending = line[:-1] + " "
            continue
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            section = line.strip("[]")
        elif section == "Service":
            key, _, value = line.partition("=")
            entries.append((key.strip(), value.strip()))
    return entries


def substitute(text: str, unit_name: str, environment: dict[str, str]) -> str:
    """systemd's specifiers (%i, %h, %S, ...) and ${VAR}/$VAR from the unit's Environment= lines."""

    def specifier(match: re.Match[str]) -> str:
        letter = match.group(1)
        if letter == "n":
            return unit_name.replace("@.", f"@{INSTANCE}.")
        if letter == "N":
            return unit_name.replace("@.", f"@{INSTANCE}.").removesuffix(".service")
        if letter == "p":
            return unit_name.split("@")[0].removesuffix(".service")
        if letter not in SPECIFIERS:
            raise AssertionError(f"{unit_name}: specifier %{letter} is not known to this test; add it")
        return SPECIFIERS[letter]

    text = re.sub(r"%(.)", specifier, text)

    def variable(match: re.Match[str]) -> str:
        name = match.group(1) or match.group(2)
        if name not in environment:
            raise AssertionError(f"{unit_name}: ${name} has no Environment= default in the unit")
        return environment[name]

    return re.sub(r"\$\{(\w+)\}|\$(\w+)", variable, text)


def unit_commands(path: Path) -> list[tuple[str, list[str]]]:
    """(key, argv) of every Exec* line of the unit, substituted as systemd would."""
    environment: dict[str, str] = {}
    commands: list[tuple[str, str]] = []
    for key, value in _entries(path):
        if key == "Environment":
            for assignment in shlex.split(value):
                name, _, setting = assignment.partition("=")
                environment[name] = setting
        elif key in COMMAND_KEYS:
            commands.append((key, value))
    out = []
    for key, value in commands:
        line = value.lstrip("-@:+!")
        out.append((key, shlex.split(substitute(line, path.name, environment))))
    return out


def parse(argv: list[str]) -> argparse.Namespace:
    """Parse ``lgpc ARGS`` with the parser that will run it; AssertionError with argparse's message."""
    assert argv[0] == "/usr/local/bin/lgpc", f"units run /usr/local/bin/lgpc, not {argv[0]}"
    args = argv[1:]
    parser = loop_parser() if args and args[0] in LOOP_COMMANDS else build_parser()
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr):
            return parser.parse_args(args)
    except SystemExit:
        raise AssertionError(f"`lgpc {shlex.join(args)}`: {stderr.getvalue().strip()}") from None


def test___every_unit___has_a_start_command() -> None:
    assert [path.name for path in UNITS] == [
        "lgpc-learner@.service",
        "lgpc-loop.service",
        "lgpc-traces-prune.service",
    ]
    for path in UNITS:
        assert any(key == "ExecStart" for key, _ in unit_commands(path)), path.name


@pytest.mark.parametrize(
    ("unit", "key", "argv"),
    [(path.name, key, argv) for path in UNITS for key, argv in unit_commands(path)],
    ids=lambda value: value if isinstance(value, str) else None,
)
def test___unit_command___parses_with_the_real_cli(unit: str, key: str, argv: list[str]) -> None:
    args = parse(argv)
    assert args.command == argv[1]


def test___learner_unit___stores_its_campaign_per_instance_in_the_state_directory() -> None:
    ((_, argv),) = unit_commands(SYSTEMD / "lgpc-learner@.service")
    args = parse(argv)
    assert args.store == f"/var/lib/lgpc/campaigns/{INSTANCE}.sqlite"
    assert args.config == f"/etc/lgpc/campaigns/{INSTANCE}.toml"
    assert args.loop == ["tcp://127.0.0.1:5560"] and args.no_progress


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("/usr/local/bin/lgpc learn --loop tcp://127.0.0.1:5560 --config /x.toml", "--store"),
        ("/usr/local/bin/lgpc loop --rig /etc/lgpc/rig.toml --daq-name Dev1", "--daq-name"),
        ("/usr/local/bin/lgpc valves-off --rig /r.toml --unpaced", "--unpaced"),
        ("/usr/bin/lgpc status x.sqlite", "/usr/local/bin/lgpc"),
    ],
)
def test___a_unit_with_a_bad_command___fails_the_check(line: str, message: str) -> None:
    with pytest.raises(AssertionError, match=re.escape(message)):
        parse(shlex.split(line))


def test___substitution___knows_the_instance_state_dir_and_environment() -> None:
    text = substitute("--store %S/lgpc/%i.sqlite --loop ${EP} 100%%", "a@.service", {"EP": "tcp://h:1"})
    assert text == f"--store /var/lib/lgpc/{INSTANCE}.sqlite --loop tcp://h:1 100%"
    with pytest.raises(AssertionError, match="MISSING"):
        substitute("$MISSING", "a@.service", {})
