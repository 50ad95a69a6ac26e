"""Fault injection: a small campaign through an unpaced simulated loop, killed at seeded points.

Used by tests/faults/ and bench/faults.py. A ``Rig`` is one ``lgpc loop --daq sim --unpaced``
on a fixed port (so it can be killed and started again at the same address, on the same spool);
a ``Learner`` is one ``lgpc learn`` process. The counts compare what happened with what
exactly-once promises: no evaluation run twice, no result left in the spool, no row twice.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CONFIG = """
[evolution]
population = 10
tournament = 4
[timeline]
settle_s = 0.05
window_s = 0.1
baseline_window_s = 0.1
rest_s = 0.0
[refinements]
reevaluate_top = 2
reevaluations = 1
pre_evaluation_s = 0.1
[traces]
short_s = 0.1
[stopping]
generations = 3
"""
"""SIMFF, population 10, 3 generations, 0.1 s windows: about 22 evaluations."""

CAMPAIGN_SEED = 5
LOOP_SEED = 11
READY_TIMEOUT_S = 120.0
CAMPAIGN_TIMEOUT_S = 240.0
COMPARED = {
    "evaluations": "SELECT idx, kind, purpose, generation, law_hash, merge_key, seed, j, mean_cp, valid,"
    " baseline_idx FROM evaluations ORDER BY idx",
    "individuals": "SELECT generation, position, law_hash, merge_key, law_json, operator, parents, preeval"
    " FROM individuals ORDER BY generation, position",
    "rankings": "SELECT generation, rank, position, law_hash, cost, n_evaluations, status FROM rankings"
    " ORDER BY generation, rank",
    "generations": "SELECT generation, rng_state, baseline_idx, best_hash, best_cost, n_evaluations"
    " FROM generations ORDER BY generation",
    "traces": "SELECT eval_idx, kind, n_samples, cp, commands FROM traces ORDER BY eval_idx, kind",
}
"""What an interrupted campaign must share with the uninterrupted one (timestamps and run ids excluded)."""

_INDEX = re.compile(r"-e(\d+)-a\d+")


def free_port() -> int:
    """A TCP port nothing listens on right now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _python(*args: str) -> list[str]:
    return [sys.executable, *args]


@dataclass
class Rig:
    """One simulated loop at a fixed address; ``start`` again after a kill reuses the spool."""

    folder: Path
    port: int = field(default_factory=free_port)
    process: subprocess.Popen[bytes] | None = None
    starts: int = 0
    generations: int = 3
    """The loop-fault run asks for more, so that every fault goes in long before its campaign ends."""

    @property
    def endpoint(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    @property
    def spool(self) -> Path:
        return self.folder / "spool"

    @property
    def traces(self) -> Path:
        return self.folder / "traces"

    @property
    def log_path(self) -> Path:
        return self.folder / "loop.log"

    def start(self) -> None:
        """Start the loop and wait for its ready file."""
        ready = self.folder / "loop.ready"
        ready.unlink(missing_ok=True)
        command = _python(
            "-m", "rt_loop", "loop", "--daq", "sim", "--unpaced", "--no-realtime",
            "--endpoint", self.endpoint, "--ready-file", str(ready), "--rest-s", "0",
            "--min-baseline-window-s", "0.1", "--spool-dir", str(self.spool), "--trace-dir", str(self.traces),
            "--seed", str(LOOP_SEED),
        )
        with self.log_path.open("ab") as log:
            self.process = subprocess.Popen(
                command, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ, PYTHONUNBUFFERED="1")
            )
        self.starts += 1
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not ready.exists():
            if self.process.poll() is not None:
                status = self.process.returncode
                raise AssertionError(f"loop exited with {status} before ready:\n{self.log()}")
            if time.monotonic() > deadline:
                raise AssertionError(f"loop not ready within {READY_TIMEOUT_S} s:\n{self.log()}")
            time.sleep(0.02)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def companion_pid(self) -> int | None:
        """The companion process of the running loop (from its last ``loop_ready`` line)."""
        pid = None
        for entry in _json_lines(self.log()):
            if entry.get("event") == "loop_ready":
                pid = entry.get("companion_pid")
        return None if pid is None else int(pid)

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def signal_loop(self, signum: int) -> None:
        """Signal the loop process and wait until it is gone."""
        assert self.process is not None
        self.process.send_signal(signum)
        try:
            self.process.wait(30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(10)

    def signal_companion(self, signum: int) -> None:
        """Signal the companion; the loop either carries on or exits (then it is started again)."""
        pid = self.companion_pid()
        assert pid is not None, "the loop did not log its companion's pid"
        os.kill(pid, signum)
        started = time.monotonic()
        while self.alive() and time.monotonic() - started < 30.0:
            if signum == signal.SIGTERM and _running(pid) and time.monotonic() - started > 0.3:
                return  # the companion ignores SIGTERM (the loop stops it in order): nothing to see
            time.sleep(0.02)

    def stop(self) -> None:
        if self.alive():
            self.signal_loop(signal.SIGTERM)


def _running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie waiting for its parent."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


@dataclass
class Learner:
    """``lgpc learn`` on one store and one loop, restartable."""

    folder: Path
    store: Path
    endpoint: str
    process: subprocess.Popen[bytes] | None = None
    starts: int = 0
    generations: int = 3
    """The loop-fault run asks for more, so that every fault goes in long before its campaign ends."""

    @property
    def log_path(self) -> Path:
        return self.folder / "learn.log"

    def start(self) -> None:
        config = self.folder / "campaign.toml"
        config.write_text(CONFIG.replace("generations = 3", f"generations = {self.generations}"))
        command = _python(
            "-m", "learner.cli", "--log-json", "learn", "--loop", self.endpoint, "--preset", "SIMFF",
            "--config", str(config), "--store", str(self.store), "--seed", str(CAMPAIGN_SEED),
            "--no-progress", "--no-render", "--connect-timeout", "60",
        )
        with self.log_path.open("ab") as log:
            self.process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
        self.starts += 1

    def wait(self, timeout_s: float = CAMPAIGN_TIMEOUT_S) -> int:
        assert self.process is not None
        try:
            return self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(10)
            tail = self.log_tail()
            raise AssertionError(f"the campaign did not end within {timeout_s} s:\n{tail}") from None

    def kill(self, signum: int) -> int:
        assert self.process is not None
        self.process.send_signal(signum)
        return self.wait(60)

    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def log_tail(self, lines: int = 30) -> str:
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        return "\n".join(text.splitlines()[-lines:])


def committed(store: Path) -> int:
    """Evaluations committed so far (0 before the table exists); read-only."""
    if not store.exists() or store.stat().st_size == 0:
        return 0
    for _ in range(50):
        try:
            db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5.0)
            try:
                return int(db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0])
            finally:
                db.close()
        except sqlite3.OperationalError as exc:
            if "no such table" in str(exc):
                return 0
            time.sleep(0.01)
    raise AssertionError(f"cannot read {store} while the learner writes it")


def wait_until_committed(
    learner: Learner, at_least: int, timeout_s: float = CAMPAIGN_TIMEOUT_S, rig: Rig | None = None
) -> bool:
    """True once the store holds ``at_least`` evaluations; False if the campaign ended first.

    With ``rig``, a loop that stopped (it follows a dead companion) is started again meanwhile.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if committed(learner.store) >= at_least:
            return True
        if not learner.running():
            return committed(learner.store) >= at_least
        if rig is not None and not rig.alive():
            rig.start()
        time.sleep(0.002)
    raise AssertionError(f"no {at_least} evaluations within {timeout_s} s:\n{learner.log_tail()}")


# ----- the counts ----------------------------------------------------------------------------


def _json_lines(text: str) -> list[dict[str, Any]]:
    found = []
    for line in text.splitlines():
        if line.startswith("{"):
            try:
                found.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return found


def results_per_index(rig: Rig) -> dict[int, set[str]]:
    """Result ids the loop spooled for each evaluation index (its ``result`` log lines).

    A result is logged after it is spooled, so a loop killed before spooling it (its trace file
    may exist) does not count: running that evaluation again is no re-run, nothing was kept.
    """
    produced: dict[int, set[str]] = defaultdict(set)
    for entry in _json_lines(rig.log()):
        if entry.get("event") == "result":
            match = _INDEX.search(str(entry.get("eval_id", "")))
            if match:
                produced[int(match.group(1))].add(str(entry["result_id"]))
    return produced


def reruns(rig: Rig) -> int:
    """Evaluations the loop finished more than once (a result kept and run again)."""
    return sum(len(ids) - 1 for ids in results_per_index(rig).values() if ids)


def orphans(rig: Rig) -> int:
    """Results left in the spool after the campaign ended (nobody will ever ack them)."""
    return sum(1 for path in rig.spool.glob("*") if path.is_file()) if rig.spool.is_dir() else 0


def duplicate_rows(store: Path) -> int:
    """Rows recording a result already recorded (same loop result id, or the same result twice)."""
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
    try:
        count = 0
        for table in ("evaluations", "companion_results"):
            columns = {row[1] for row in db.execute(f"PRAGMA table_info({table})")}
            if "result_id" in columns:
                count += db.execute(
                    f"SELECT COUNT(result_id) - COUNT(DISTINCT result_id) FROM {table}"
                ).fetchone()[0]
            count += db.execute(
                f"SELECT COUNT(*) - COUNT(DISTINCT result_json) FROM {table}"
            ).fetchone()[0]
        return int(count)
    finally:
        db.close()


def snapshot(store: Path) -> dict[str, list[tuple[Any, ...]]]:
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
    try:
        return {name: [tuple(row) for row in db.execute(sql)] for name, sql in COMPARED.items()}
    finally:
        db.close()


# ----- the scenarios -------------------------------------------------------------------------


@dataclass
class Suite:
    """The three runs of one fault-injection suite."""

    reference: Outcome
    learner: Outcome
    loop: Outcome


def run_suite(folder: Path, kills: int = 10, seed: int = 1) -> Suite:
    """The uninterrupted run, the learner faults and the loop faults, side by side (own loops each)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(3) as pool:
        reference = pool.submit(uninterrupted, folder / "reference")
        learner = pool.submit(learner_faults, folder / "learner", kills, seed)
        loop = pool.submit(loop_faults, folder / "loop", seed + 1)
        return Suite(reference.result(), learner.result(), loop.result())


@dataclass
class Outcome:
    """What one scenario did and found."""

    store: Path
    learner_kills: int = 0
    learner_terms: int = 0
    loop_kills: int = 0
    companion_kills: int = 0
    loop_terms: int = 0
    companion_terms: int = 0
    reruns: int = 0
    orphans: int = 0
    duplicate_rows: int = 0
    evaluations: int = 0
    wall_s: float = 0.0
    faults: list[str] = field(default_factory=list)
    """Each fault as it was injected: ``name@committed``."""

    @property
    def loop_side_kills(self) -> int:
        return self.loop_kills + self.companion_kills


def _finish(rig: Rig, learner: Learner, outcome: Outcome, started: float) -> Outcome:
    deadline = time.monotonic() + CAMPAIGN_TIMEOUT_S
    while learner.running() and time.monotonic() < deadline:
        if not rig.alive():
            rig.start()
        time.sleep(0.02)
    status = learner.wait(1.0)
    if status != 0:
        raise AssertionError(f"the campaign exited with {status}:\n{learner.log_tail()}")
    rig.stop()
    outcome.reruns = reruns(rig)
    outcome.orphans = orphans(rig)
    outcome.duplicate_rows = duplicate_rows(learner.store)
    outcome.evaluations = committed(learner.store)
    outcome.wall_s = time.perf_counter() - started
    return outcome


def uninterrupted(folder: Path) -> Outcome:
    """The reference: the same campaign on a fresh loop, nothing killed."""
    folder.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rig = Rig(folder)
    rig.start()
    learner = Learner(folder, folder / "campaign.sqlite", rig.endpoint)
    try:
        learner.start()
        return _finish(rig, learner, Outcome(learner.store), started)
    finally:
        rig.stop()


LAST_POINT = 15
"""Faults go in before this many evaluations are committed (the campaign has about 20)."""


def learner_faults(folder: Path, kills: int = 10, seed: int = 1) -> Outcome:
    """kill -9 the learner at ``kills`` seeded points (then one SIGTERM), restarting it each time."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    points = sorted(rng.sample(range(1, max(LAST_POINT, kills + 2)), kills + 1))
    signals = [signal.SIGKILL] * kills + [signal.SIGTERM]
    rng.shuffle(signals)
    started = time.perf_counter()
    rig = Rig(folder)
    rig.start()
    learner = Learner(folder, folder / "campaign.sqlite", rig.endpoint)
    outcome = Outcome(learner.store)
    try:
        learner.start()
        for point, signum in zip(points, signals, strict=True):
            if not wait_until_committed(learner, point):
                break
            time.sleep(rng.uniform(0.0, 0.03))
            if not learner.running():
                break
            outcome.faults.append(f"learner_{signum.name}@{committed(learner.store)}")
            learner.kill(signum)
            if signum == signal.SIGKILL:
                outcome.learner_kills += 1
            else:
                outcome.learner_terms += 1
            learner.start()
        return _finish(rig, learner, outcome, started)
    finally:
        if learner.running():
            learner.kill(signal.SIGKILL)
        rig.stop()


LOOP_FAULTS = ("loop_kill", "loop_kill", "loop_kill", "companion_kill", "companion_kill", "companion_kill",
               "loop_term", "companion_term")


def loop_faults(folder: Path, seed: int = 2) -> Outcome:
    """kill -9 and SIGTERM the loop and its companion at seeded points; the loop is started again.

    The points come early (a loop that restarts hands back several kept results at once, so the
    count jumps) and all faults go in before the campaign can end.
    """
    folder.mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    faults = list(LOOP_FAULTS)
    rng.shuffle(faults)
    points = list(range(1, len(faults) + 1))  # one fault per commit, all well before the campaign can end
    started = time.perf_counter()
    rig = Rig(folder)
    rig.start()
    learner = Learner(folder, folder / "campaign.sqlite", rig.endpoint, generations=6)
    outcome = Outcome(learner.store)
    try:
        learner.start()
        for point, fault in zip(points, faults, strict=True):
            if not wait_until_committed(learner, point, rig=rig):
                break
            time.sleep(rng.uniform(0.0, 0.03))
            if not learner.running():
                break
            signum = signal.SIGKILL if fault.endswith("kill") else signal.SIGTERM
            outcome.faults.append(f"{fault}@{committed(learner.store)}")
            if fault.startswith("loop"):
                rig.signal_loop(signum)
            else:
                rig.signal_companion(signum)
            setattr(outcome, f"{fault}s", getattr(outcome, f"{fault}s") + 1)
            if rig.alive():
                continue
            rig.start()
        return _finish(rig, learner, outcome, started)
    finally:
        if learner.running():
            learner.kill(signal.SIGKILL)
        rig.stop()
