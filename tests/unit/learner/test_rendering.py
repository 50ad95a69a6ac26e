"""Bounded rendering: sympy runs in a worker stopped at the budget; the exact form is shown instead."""

from __future__ import annotations

import time
from multiprocessing.connection import Connection

import pytest

from learner.cli import main
from learner.lgp import simplified_expression
from learner.lgp.expression import display_exact_expression
from learner.lgp.rendering import BoundedRenderer, render_budget_s
from learner.rig.laws import law_from_text

LAW = law_from_text("H(h5/h8 - 0.622)")


def serve_forever_in_c(connection: Connection) -> None:
    """A worker that never answers a law (as if stuck in C code, where its timer cannot reach)."""
    connection.send(("ready", ""))
    connection.recv()
    while True:
        time.sleep(3600)


def test___within_budget___the_simplified_form() -> None:
    with BoundedRenderer(30.0) as renderer:
        shown = renderer.simplified(LAW)
    assert shown.simplified and shown.text == simplified_expression(LAW) and shown.reason is None


def test___past_budget___exact_form_said_so_and_the_worker_goes_on() -> None:
    heavy = law_from_text("b1 = tanh(sin(h1*h2) + cos(h3*h1)); b2 = sin(h2)*cos(h2); b3 = h3; b4 = h1 - h2")
    with BoundedRenderer(1e-4) as renderer:
        start = time.perf_counter()
        shown = renderer.simplified(heavy)
        elapsed = time.perf_counter() - start
        assert not shown.simplified and "exceeded the 0.0001 s budget" in (shown.reason or "")
        assert shown.text == display_exact_expression(heavy)
        assert renderer.cut_off == [heavy.content_hash()]
        renderer.budget_s = 30.0
        again = renderer.simplified(LAW)
    assert again.simplified and again.text == simplified_expression(LAW)
    assert elapsed < 30.0


def test___a_worker_the_timer_cannot_stop___is_killed_and_replaced() -> None:
    with BoundedRenderer(0.2, serve=serve_forever_in_c) as renderer:
        shown = renderer.simplified(LAW)
        assert not shown.simplified and "budget" in (shown.reason or "")
        first = renderer._process
        assert first is None, "the stuck worker was killed"


def test___budget___from_the_environment_and_the_cli(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LGPC_RENDER_BUDGET_S", "2.5")
    assert render_budget_s() == 2.5
    monkeypatch.setenv("LGPC_RENDER_BUDGET_S", "nonsense")
    assert render_budget_s() == 1.0
    with pytest.raises(ValueError, match="positive"):
        BoundedRenderer(0.0)


def test___bad_cli_budget___one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--render-budget-s", "0", "config", "--plant"]) == 2
    assert "--render-budget-s must be a positive number" in capsys.readouterr().err
