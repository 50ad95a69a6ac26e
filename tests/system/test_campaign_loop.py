"""Campaigns through real loop processes (simulated DAQ, unpaced) over ZeroMQ."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import pytest

from learner.loop_process import LoopProcess
from learner.store import CampaignStore
from tests.system.campaign_helpers import kill_when, lgpc_command, write_config

pytestmark = pytest.mark.system

LOOP_OPTIONS = ["--min-baseline-window-s", "0.5", "--rest-s", "0.2"]


def learn(config: Path, store: Path, *endpoints: str) -> list[str]:
    loops = [part for endpoint in endpoints for part in ("--loop", endpoint)]
    return lgpc_command(
        "learn",
        *loops,
        "--preset",
        "SIMFF",
        "--config",
        str(config),
        "--store",
        str(store),
        "--seed",
        "3",
        "--no-progress",
        "--no-render",
    )


def check_complete(store_path: Path, generations: int) -> list[tuple[Any, ...]]:
    store = CampaignStore(store_path, create=False)
    try:
        indices = [row[0] for row in store.query("SELECT idx FROM evaluations ORDER BY idx")]
        assert indices == list(range(len(indices))), "no evaluation lost or counted twice"
        ranked = [
            row[0] for row in store.query("SELECT generation FROM generations WHERE ranked_utc IS NOT NULL")
        ]
        assert ranked == list(range(1, generations + 1))
        return [
            tuple(row)
            for row in store.query(
                "SELECT kind, purpose, source, j, valid, result_json FROM evaluations ORDER BY idx"
            )
        ]
    finally:
        store.close()


def test___campaign_through_a_loop_process___records_its_results(tmp_path: Path) -> None:
    loop = LoopProcess(tmp_path / "loop", extra=LOOP_OPTIONS)
    try:
        config = write_config(tmp_path, window_s=1.0, rest_s=0.2, generations=2)
        store = tmp_path / "c.sqlite"
        done = subprocess.run(learn(config, store, loop.endpoint), capture_output=True, timeout=600)
        assert done.returncode == 0, done.stderr.decode()[-3000:]
        assert b"best laws of generation 2" in done.stdout
        rows = check_complete(store, 2)
        import json

        for kind, _, source, j, valid, result_json in rows:
            result = json.loads(result_json)
            assert (
                source == loop.endpoint and result["daq"] == "sim" and result["timing"]["clock"] == "unpaced"
            )
            if kind == "law" and valid:
                assert 0.5 < j < 1.6
        campaign = CampaignStore(store, create=False)
        traces = {
            tuple(r)
            for r in campaign.query(
                "SELECT e.kind, t.kind FROM traces t JOIN evaluations e ON e.idx = t.eval_idx"
            )
        }
        commands = campaign.query(
            "SELECT commands FROM traces t JOIN evaluations e ON e.idx = t.eval_idx"
            " WHERE e.kind = 'law' LIMIT 1"
        )
        campaign.close()
        assert {("baseline", "short"), ("law", "short"), ("law", "full")} <= traces
        assert commands[0][0] is not None
        assert not list((tmp_path / "loop" / "spool").glob("*.msgpack")), "every result acknowledged"
    finally:
        assert loop.stop() == 0


def test___learner_killed_and_restarted___claims_what_the_loop_kept(tmp_path: Path) -> None:
    loop = LoopProcess(tmp_path / "loop", extra=LOOP_OPTIONS)
    try:
        # Kill points well below the campaign's total (which varies with the loop's noise:
        # a first generation alone has a baseline and 16 laws before its re-evaluations).
        config = write_config(tmp_path, window_s=1.0, rest_s=0.2, generations=3)
        store = tmp_path / "c.sqlite"
        for at_least in (3, 12):
            log = tmp_path / f"learn-{at_least}.log"
            with log.open("wb") as sink:
                process = subprocess.Popen(learn(config, store, loop.endpoint), stdout=sink, stderr=sink)
                try:
                    kill_when(process, store, at_least)
                except AssertionError as exc:
                    raise AssertionError(f"{exc}; learner output:\n{log.read_text()[-3000:]}") from None
        done = subprocess.run(learn(config, store, loop.endpoint), capture_output=True, timeout=600)
        assert done.returncode == 0, done.stderr.decode()[-3000:]
        check_complete(store, 3)
        assert not list((tmp_path / "loop" / "spool").glob("*.msgpack"))
    finally:
        assert loop.stop() == 0


def test___loop_that_disappears___is_waited_for_and_its_work_sent_again(tmp_path: Path) -> None:
    loop = LoopProcess(tmp_path / "loop", extra=LOOP_OPTIONS)
    endpoint = loop.endpoint
    config = write_config(tmp_path, window_s=1.0, rest_s=0.2, generations=2)
    store = tmp_path / "c.sqlite"
    learner = subprocess.Popen(learn(config, store, endpoint), stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    restarted = None
    try:
        from tests.system.campaign_helpers import count_evaluations, wait_for

        wait_for(lambda: count_evaluations(store) >= 8, 300)
        loop.kill()
        restarted = LoopProcess(tmp_path / "loop", extra=LOOP_OPTIONS, endpoint=endpoint)
        _, err = learner.communicate(timeout=600)
        assert learner.returncode == 0, err.decode()[-3000:]
        # The learner notices either a request that times out (loop_down) or, if the new loop is up
        # first, the lost lease (loop_restarted); which comes first is the machine's business.
        assert (b"loop_down" in err or b"loop_restarted" in err) and b"loop_rebaseline" in err
        check_complete(store, 2)
        campaign = CampaignStore(store, create=False)
        companions = campaign.query("SELECT source, result_json FROM companion_results")
        campaign.close()
        assert companions and all(row[0] == endpoint and '"kind":"baseline"' in row[1] for row in companions)
    finally:
        if learner.poll() is None:
            learner.kill()
        if restarted is not None:
            assert restarted.stop() == 0


def test___two_loops___share_the_evaluations_and_each_measures_its_baseline(tmp_path: Path) -> None:
    first = LoopProcess(tmp_path / "loop-a", extra=LOOP_OPTIONS)
    second = LoopProcess(tmp_path / "loop-b", extra=[*LOOP_OPTIONS, "--seed", "5"])
    try:
        config = write_config(tmp_path, window_s=1.0, rest_s=0.2, generations=2)
        store = tmp_path / "c.sqlite"
        done = subprocess.run(
            learn(config, store, first.endpoint, second.endpoint), capture_output=True, timeout=600
        )
        assert done.returncode == 0, done.stderr.decode()[-3000:]
        rows = check_complete(store, 2)
        sources = {source for kind, _, source, *_ in rows if kind == "law"}
        assert sources == {first.endpoint, second.endpoint}
        campaign = CampaignStore(store, create=False)
        companions = campaign.query(
            "SELECT c.source FROM companion_results c JOIN evaluations e ON e.idx = c.eval_idx"
            " WHERE e.kind = 'baseline'"
        )
        baselines = campaign.query("SELECT source FROM evaluations WHERE kind = 'baseline'")
        campaign.close()
        assert len(companions) == len(baselines) >= 2
        assert {row[0] for row in companions} == {second.endpoint}
        assert {row[0] for row in baselines} == {first.endpoint}
    finally:
        assert first.stop() == 0
        assert second.stop() == 0
