"""The ``lgpc`` command registry: one module per command, no import circles, a light parser."""

from __future__ import annotations

import subprocess
import sys

import grimp
import pytest

from learner.cli.app import COMMANDS, build_parser, command_modules


def test___every_registered_module___has_add_parser_and_run() -> None:
    for module in command_modules():
        assert callable(module.add_parser) and callable(module.run), module.__name__


def test___lgpc_help___lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    out = capsys.readouterr().out
    for name in ("campaign", "learn", "demo", "config", "export", "report", "status", "sweep", "loop"):
        assert name in out
    assert len(COMMANDS) == len(set(COMMANDS))


def test___building_the_parser___imports_nothing_heavy() -> None:
    code = (
        "import sys; from learner.cli.app import build_parser; build_parser(); "
        "heavy = ('sympy', 'matplotlib', 'dask', 'distributed', 'numba', 'zmq', 'pydantic', 'numpy'); "
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("first", "second"),
    [
        ("learner.demo", "learner.cli.demo"),
        ("learner.config", "learner.presets"),
        ("sim_plant.sweep", "learner.report.figures"),
    ],
)
def test___former_import_circles___run_one_way_only(first: str, second: str) -> None:
    graph = grimp.build_graph("learner", "sim_plant", "protocol")
    forward = graph.chain_exists(importer=second, imported=first)
    backward = graph.chain_exists(importer=first, imported=second)
    assert not (forward and backward), f"{first} and {second} import each other"


def test___plot_sweep___exists_once() -> None:
    graph = grimp.build_graph("learner", "sim_plant", "protocol")
    assert "sim_plant.sweep_figure" not in graph.modules
