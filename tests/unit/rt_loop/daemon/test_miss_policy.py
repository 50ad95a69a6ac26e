"""The missed-deadline rule of a window: rate per 10^4 ticks, longest late run, the count override."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.messages import Baseline
from rt_loop.daemon.collector import late_runs
from rt_loop.daemon.config import LoopConfig
from rt_loop.daemon.jobs import baseline_job
from rt_loop.daemon.main import main
from rt_loop.daemon.miss_policy import MissPolicy
from rt_loop.daemon.outcome import ResultContext, WindowReport, invalid_reasons
from rt_loop.law.kernel import WindowStats

RATE_HZ = 2000
WINDOW = 20_000
"""A 10 s window at 2 kHz."""


def _report(missed: int, window_ticks: int = WINDOW) -> WindowReport:
    stats = WindowStats(window_ticks, -0.2, [-0.2] * 16, [0.0] * 4, [0] * 4, 0, 0, 0, 0)
    return WindowReport(1, "b", window_ticks, stats, missed, 0, 0, 1.0, 400.0, 0.0, 0, [])


def _reasons(config: LoopConfig, missed: int, longest_late_run: int, window_ticks: int = WINDOW) -> list[str]:
    request = Baseline(id=1, eval_id="b", window_s=window_ticks / RATE_HZ)
    job = baseline_job(request, LoopConfig(min_baseline_window_s=0.1), RATE_HZ)
    context = ResultContext("software", False, config.miss_policy, RATE_HZ, "cal", "sim", 0, None)
    return invalid_reasons(job, _report(missed, window_ticks), context, longest_late_run)


def test___defaults___are_a_rate_and_a_late_run_not_a_count() -> None:
    policy = LoopConfig().miss_policy
    assert policy.max_missed_per_window is None
    assert policy.max_missed_per_1e4_ticks > 0 and policy.max_late_run_ticks > 0


def test___rate_at_the_limit___is_valid() -> None:
    config = LoopConfig(max_missed_per_1e4_ticks=10, max_late_run_ticks=20)
    assert _reasons(config, missed=20, longest_late_run=3) == []


def test___rate_over_the_limit___says_the_rate_the_limit_and_by_how_much() -> None:
    config = LoopConfig(max_missed_per_1e4_ticks=10, max_late_run_ticks=20)
    (reason,) = _reasons(config, missed=21, longest_late_run=3)
    assert reason == (
        "21 missed deadlines in 20000 window ticks = 10.50 per 10^4 ticks, over "
        "max_missed_per_1e4_ticks = 10 by 0.50 (this window allows 20)"
    )


def test___short_window___allows_proportionally_fewer() -> None:
    config = LoopConfig(max_missed_per_1e4_ticks=10, max_late_run_ticks=20)
    assert _reasons(config, missed=2, longest_late_run=1, window_ticks=2000) == []
    assert "this window allows 2" in _reasons(config, missed=3, longest_late_run=1, window_ticks=2000)[0]


def test___late_run_at_the_limit___is_valid() -> None:
    config = LoopConfig(max_missed_per_1e4_ticks=10, max_late_run_ticks=20)
    assert _reasons(config, missed=20, longest_late_run=20) == []


def test___late_run_over_the_limit___says_the_run_the_stall_and_by_how_much() -> None:
    config = LoopConfig(max_missed_per_1e4_ticks=10, max_late_run_ticks=20)
    (reason,) = _reasons(config, missed=20, longest_late_run=21)
    assert reason == "21 missed deadlines in a row (a 10.5 ms stall), over max_late_run_ticks = 20 by 1"


def test___both_limits_exceeded___both_are_named() -> None:
    config = LoopConfig(max_missed_per_1e4_ticks=1, max_late_run_ticks=0)
    reasons = _reasons(config, missed=5, longest_late_run=5)
    assert len(reasons) == 2
    assert "max_missed_per_1e4_ticks = 1 by 1.50" in reasons[0]
    assert "max_late_run_ticks = 0 by 5" in reasons[1]


def test___zero_rate___invalidates_any_miss() -> None:
    config = LoopConfig(max_missed_per_1e4_ticks=0, max_late_run_ticks=100)
    assert _reasons(config, missed=0, longest_late_run=0) == []
    assert _reasons(config, missed=1, longest_late_run=1)


def test___count_override_at_its_limit___is_valid_and_ignores_rate_and_run() -> None:
    config = LoopConfig(max_missed_per_window=50, max_missed_per_1e4_ticks=0, max_late_run_ticks=0)
    assert _reasons(config, missed=50, longest_late_run=50) == []


def test___count_override_exceeded___names_the_key_and_the_excess() -> None:
    config = LoopConfig(max_missed_per_window=0)
    (reason,) = _reasons(config, missed=3, longest_late_run=1)
    assert reason.startswith("3 missed deadlines in the window, over max_missed_per_window = 0 by 3")
    assert "replaces max_missed_per_1e4_ticks and max_late_run_ticks" in reason


def test___count_override_from_toml_text___keeps_its_old_meaning() -> None:
    policy = LoopConfig.model_validate({"max_missed_per_window": 0}).miss_policy
    assert policy.allowed_missed(WINDOW) == 0
    assert policy.violations(0, WINDOW, 0, RATE_HZ) == []
    assert policy.violations(1, WINDOW, 1, RATE_HZ)


@pytest.mark.parametrize("key", ["max_missed_per_1e4_ticks", "max_late_run_ticks", "max_missed_per_window"])
def test___negative_limit___is_a_config_error(key: str) -> None:
    with pytest.raises(ValueError, match=key):
        LoopConfig.model_validate({key: -1})


def test___late_runs___longest_and_trailing_with_a_carry() -> None:
    flags = np.array([1, 1, 0, 1, 1, 1, 0, 1], dtype=bool)
    assert late_runs(flags, 0) == (3, 1)
    assert late_runs(flags, 5) == (7, 1)
    assert late_runs(np.zeros(4, dtype=bool), 9) == (0, 0)
    assert late_runs(np.ones(4, dtype=bool), 9) == (13, 13)
    assert late_runs(np.zeros(0, dtype=bool), 9) == (0, 9)


@given(st.lists(st.booleans(), max_size=60), st.integers(1, 5))
def test___late_runs_over_chunks___equal_one_pass(flags: list[bool], n_chunks: int) -> None:
    longest = run = 0
    for flag in flags:
        run = run + 1 if flag else 0
        longest = max(longest, run)
    array = np.array(flags, dtype=bool)
    best = carry = 0
    for chunk in np.array_split(array, n_chunks):
        found, carry = late_runs(chunk, carry)
        best = max(best, found)
    assert best == longest and carry == run


def test___policy_type___is_what_the_config_builds() -> None:
    config = LoopConfig(max_missed_per_1e4_ticks=2.5, max_late_run_ticks=7)
    assert config.miss_policy == MissPolicy(2.5, 7, None)


def test___bad_limit_on_the_command_line___is_one_line_naming_the_key(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["loop", "--set", "max_late_run_ticks=-1", "--print-config"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "max_late_run_ticks" in err and "greater than or equal to 0" in err
