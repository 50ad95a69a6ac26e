"""``lgpc rig``: operate a loop over the protocol: its state, jobs, laws, replays, zeros, taps, traces.

Each subcommand is one small function on a ``learner.rig.session`` session; refusals
(unreachable, lease held, FAULT, a rejected request) are one line and exit status 2.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from learner.errors import ConfigError

SUBCOMMANDS = ("status", "watch", "reset", "abort", "run", "replay", "zero", "check", "trace")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``lgpc rig SUBCOMMAND``; every subcommand takes --loop, --timeout and --server-key."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "rig", help="operate a loop: status, watch, reset, abort, run LAW, replay FILE, zero, check"
    )
    sub = parser.add_subparsers(dest="rig_command", metavar="SUBCOMMAND")
    sub.required = True
    helps = {
        "status": "state, lease, jobs, baseline, FAULT reason, timing (no lease needed)",
        "watch": "the status, refreshed until Ctrl-C",
        "reset": "leave FAULT (valves stay OFF)",
        "abort": "drop one evaluation (EVAL_ID) or all, valves OFF",
        "run": "evaluate one law (an expression, a LawSpec JSON or a laws.json entry)",
        "replay": "evaluate a command sequence (CSV or NPY, N x 4 or N x 1 of 0/1)",
        "zero": "measure the wind-off zeros; print them or write them into the rig file",
        "check": "per-tap mean, std, NaNs; flag dead, saturated or noisy taps",
        "trace": "copy a result's HDF5 trace from the loop (chunked, CRC-checked; no lease needed)",
    }
    commands = {name: sub.add_parser(name, help=text, description=text) for name, text in helps.items()}
    for name, command in commands.items():
        _connection_options(command, lease=name not in ("status", "watch", "trace"))
        command.set_defaults(command_name=f"rig {name}")
    commands["watch"].add_argument("--interval", type=float, default=1.0, metavar="S", help="refresh period")
    commands["watch"].add_argument(
        "--count", type=int, default=0, metavar="N", help="stop after N refreshes (0: until Ctrl-C)"
    )
    commands["abort"].add_argument("eval_id", nargs="?", metavar="EVAL_ID", help="default: every job")
    run = commands["run"]
    run.add_argument("law", metavar="LAW", help="e.g. 'H(h5/h8 - 0.622)', law.json, or laws.json")
    run.add_argument("--pick", metavar="HASH|INDEX", help="the laws.json entry (default: lowest mean J)")
    replay = commands["replay"]
    replay.add_argument("file", metavar="FILE", help="commands: .npy, or CSV rows of 4 (or 1) 0/1 values")
    for command in (run, replay):
        command.add_argument("--window-s", type=float, metavar="S", help="default: the loop's window_s")
        command.add_argument("--settle-s", type=float, metavar="S", help="default: the loop's settle_s")
        command.add_argument("--baseline", action="store_true", help="measure a new baseline first")
        command.add_argument("--no-trace", action="store_true", help="do not record an HDF5 trace")
    for name, seconds in (("zero", 10.0), ("check", 5.0)):
        commands[name].add_argument(
            "--seconds", type=float, default=seconds, metavar="S", help="how long to measure (at most 60)"
        )
    zero = commands["zero"]
    zero.add_argument("--rig", required=True, metavar="FILE", help="the rig file the loop was started with")
    zero.add_argument("--write", action="store_true", help="write the zeros into --rig (backup kept)")
    trace = commands["trace"]
    trace.add_argument("result_id", metavar="RESULT_ID", help="as `lgpc rig run` prints it")
    trace.add_argument("--out", metavar="FILE", help="where to write it (default ./RESULT_ID.h5)")
    check = commands["check"]
    check.add_argument("--rig", metavar="FILE", help="the loop's rig file: flags taps at its volt range")
    check.add_argument("--dead-std", type=float, default=1e-4, metavar="CP", help="dead below this std")
    check.add_argument("--noisy-std", type=float, default=0.1, metavar="CP", help="noisy above this std")
    return parser


def _connection_options(parser: argparse.ArgumentParser, lease: bool) -> None:
    from learner.rig.session import DEFAULT_ENDPOINT

    parser.add_argument(
        "--loop",
        metavar="tcp://HOST:PORT",
        help=f"the loop (default $LGPC_LOOP_ENDPOINT, else {DEFAULT_ENDPOINT})",
    )
    parser.add_argument("--timeout", type=float, default=5.0, metavar="S", help="seconds to wait for a reply")
    parser.add_argument(
        "--server-key", metavar="FILE", help="the loop's CURVE public key (zmq.auth certificate)"
    )
    parser.add_argument("--client-key", metavar="FILE", help="this client's CURVE .key_secret (lgpc keys)")
    if lease:
        parser.add_argument(
            "--take-lease",
            action="store_true",
            help="take the lease over from its holder (a campaign loses it until its next hello)",
        )


def run(args: argparse.Namespace) -> int:
    """Dispatch to the subcommand."""
    handlers = {
        "status": _status,
        "watch": _watch,
        "reset": _reset,
        "abort": _abort,
        "run": _run,
        "replay": _replay,
        "zero": _zero,
        "check": _check,
        "trace": _trace,
    }
    return int(handlers[args.rig_command](args))


def _session(args: argparse.Namespace, lease: bool, allow_fault: bool = False) -> Any:
    from learner.curve_keys import read_key_pair, read_public_key
    from learner.rig.session import connect, endpoint_default

    if args.timeout <= 0:
        raise ConfigError(f"--timeout {args.timeout:g}: give a positive number of seconds")
    if args.client_key and not args.server_key:
        raise ConfigError("--client-key needs --server-key (the loop's public key)")
    return connect(
        args.loop or endpoint_default(),
        args.timeout,
        lease=lease,
        take_lease=getattr(args, "take_lease", False),
        allow_fault=allow_fault,
        server_key=read_public_key(args.server_key) if args.server_key else None,
        client_keys=read_key_pair(args.client_key) if args.client_key else None,
    )


def _status(args: argparse.Namespace) -> int:
    from learner.rig.view import status_lines

    with _session(args, lease=False) as session:
        for line in status_lines(session.status(), session.endpoint):
            print(line)
    return 0


def _watch(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.live import Live

    from learner.rig.session import RigError
    from learner.rig.view import status_lines, status_table

    if args.interval <= 0 or args.count < 0:
        raise ConfigError("--interval must be positive and --count 0 or more")
    console = Console()
    with _session(args, lease=False) as session:
        refreshes = 0
        live = Live(console=console, auto_refresh=False) if console.is_terminal else None
        try:
            if live is not None:
                live.start()
            while args.count == 0 or refreshes < args.count:
                try:
                    status = session.status()
                    view: Any = status_table(status, session.endpoint)
                    lines = status_lines(status, session.endpoint)
                except RigError as exc:
                    view = lines = [f"{exc} (retrying)"]
                    view = lines[0]
                if live is not None:
                    live.update(view, refresh=True)
                else:
                    print("\n".join(lines) + "\n", flush=True)
                refreshes += 1
                if args.count == 0 or refreshes < args.count:
                    time.sleep(args.interval)
        except KeyboardInterrupt:
            pass
        finally:
            if live is not None:
                live.stop()
    return 0


def _reset(args: argparse.Namespace) -> int:
    from learner.rig.session import RigError, call

    with _session(args, lease=True, allow_fault=True) as session:
        before = session.status()
        if before.state != "FAULT":
            raise RigError(f"the loop is not in FAULT (state {before.state}); nothing to reset")
        call(session, session.client.reset, "reset")
        print(f"reset: FAULT ({before.fault_reason or 'no reason given'}) cleared; {session.status().state}")
    return 0


def _abort(args: argparse.Namespace) -> int:
    from learner.rig.session import call

    with _session(args, lease=True, allow_fault=True) as session:
        dropped = call(session, lambda: session.client.abort(args.eval_id), "abort")
        print(f"aborted: {', '.join(dropped) if dropped else 'nothing (no such job pending)'}; valves OFF")
    return 0


def _run(args: argparse.Namespace) -> int:
    from learner.rig.laws import law_from_argument

    law, name = law_from_argument(args.law, args.pick)
    return _evaluate(args, f"law {name} ({law.content_hash()[:12]})", law=law)


def _replay(args: argparse.Namespace) -> int:
    from learner.rig.replay_file import read_commands

    commands = read_commands(args.file)
    return _evaluate(args, f"replay {args.file} ({commands.shape[0]} ticks)", replay=commands)


def _evaluate(args: argparse.Namespace, what: str, **job: Any) -> int:
    from learner.rig.session import RigError, call
    from learner.rig.view import result_lines

    for flag in ("window_s", "settle_s"):
        value = getattr(args, flag)
        if value is not None and not value >= 0:
            raise ConfigError(f"--{flag.replace('_', '-')} {value:g}: give a non-negative number of seconds")
    with _session(args, lease=True) as session:
        welcome = session.welcome
        assert welcome is not None
        commands = job.get("replay")
        if commands is not None and commands.shape[0] > welcome.limits.max_replay_ticks:
            raise RigError(
                f"{what}: {commands.shape[0]} ticks exceed the loop's max_replay_ticks "
                f"({welcome.limits.max_replay_ticks}); shorten the file"
            )
        window = args.window_s if args.window_s is not None else welcome.default_window_s
        settle = args.settle_s if args.settle_s is not None else welcome.default_settle_s
        per_job = welcome.rest_s + settle + window
        if args.baseline or session.status().baseline_id is None:
            base_window = max(welcome.default_window_s, welcome.limits.min_baseline_window_s)
            print(f"measuring a baseline first ({base_window:g} s, valves OFF)")
            base_id = call(session, lambda: session.client.baseline(base_window), "baseline")
            base = session.wait_own_result(base_id, welcome.rest_s + settle + base_window + 30.0)
            if not base.result.valid:
                raise RigError(f"the baseline is invalid: {'; '.join(base.result.invalid_reasons)}")
            print(f"baseline: mean Cp {base.result.mean_cp:.4f}")
        print(f"evaluating {what}: settle {settle:g} s, window {window:g} s")
        eval_id = call(
            session,
            lambda: session.client.submit(
                **job, window_s=args.window_s, settle_s=args.settle_s, record_trace=not args.no_trace
            ),
            "evaluate",
        )
        try:
            message = session.wait_own_result(eval_id, per_job + 30.0)
        except KeyboardInterrupt:
            call(session, lambda: session.client.abort(eval_id), "abort")
            print(f"interrupted: {eval_id} aborted, valves OFF")
            return 130
        for line in result_lines(message.result):
            print(line)
        print(f"result id: {message.result_id} (`lgpc rig trace {message.result_id}` copies its trace here)")
        return 0 if message.result.valid else 1


def _trace(args: argparse.Namespace) -> int:
    from pathlib import Path

    from learner.rig.session import call

    out = Path(args.out) if args.out else Path(f"{args.result_id}.h5")
    if out.exists():
        raise ConfigError(f"--out {out} exists; remove it or give another file (never overwritten)")
    with _session(args, lease=False) as session:
        call(session, lambda: session.client.fetch_trace(args.result_id, out), f"trace {args.result_id}")
    print(f"wrote {out} ({out.stat().st_size} bytes, CRC-32 checked)")
    return 0


def _measure_unforced(args: argparse.Namespace, session: Any) -> tuple[Any, Any]:
    """A baseline with ``--seconds`` of inline unforced Cp: (result, taps x samples array)."""
    import numpy as np

    from learner.rig.session import RigError, call

    if not 0 < args.seconds <= 60:
        raise ConfigError(f"--seconds {args.seconds:g}: give 0 < S <= 60 (the loop returns at most 60 s)")
    welcome = session.welcome
    window = max(args.seconds, welcome.limits.min_baseline_window_s)
    print(f"measuring {args.seconds:g} s of unforced Cp (baseline of {window:g} s, valves OFF)")
    eval_id = call(session, lambda: session.client.baseline(window, trace_s=args.seconds), "baseline")
    message = session.wait_own_result(eval_id, welcome.rest_s + welcome.default_settle_s + window + 30.0)
    payload = message.unforced_cp
    if payload is None:
        raise RigError("the loop's baseline carried no unforced Cp trace; is it an older loop?")
    cp = np.frombuffer(payload.data, dtype="<f4").reshape(payload.shape)
    return message.result, cp


def _zero(args: argparse.Namespace) -> int:
    import numpy as np

    from learner.rig.session import RigError
    from learner.rig.zeros import new_zeros, write_zeros

    rig = _read_rig(args.rig)
    with _session(args, lease=True) as session:
        result, cp = _measure_unforced(args, session)
    if result.calibration_hash != rig.calibration_hash():
        raise RigError(
            f"--rig {args.rig} is not the loop's rig file (calibration {rig.calibration_hash()} vs the "
            f"loop's {result.calibration_hash}); give the file the loop was started with"
        )
    if not np.isfinite(cp).all():
        raise RigError(
            f"the wind-off trace has {int((~np.isfinite(cp)).sum())} non-finite samples; "
            "`lgpc rig check` shows which taps; fix them before zeroing"
        )
    q_pa = result.q_pa if result.q_pa > 0 else 1.0
    means = [float(v) for v in cp.mean(axis=1)]
    zeros = new_zeros(rig, means, q_pa)
    print(f"wind-off zeros at q = {q_pa:g} Pa (the loop's calibration q), {cp.shape[1]} samples:")
    for index, (sensor, mean, zero) in enumerate(zip(rig.sensors, means, zeros, strict=True)):
        print(
            f"  s{index + 1:<2d} {sensor.physical_channel:<12s} mean Cp {mean:+.5f}: "
            f"wind_off_zero_v {sensor.wind_off_zero_v:.6f} -> {zero:.6f} V"
        )
    if args.write:
        backup = write_zeros(args.rig, zeros)
        print(
            f"wrote the zeros into {args.rig} (previous file kept as {backup}); restart the loop to use them"
        )
    else:
        print(f"not written; give --write to put them into {args.rig}")
    print(
        "the loop's baseline is now this wind-off one: measure one with the wind on before laws (--baseline)"
    )
    return 0


def _check(args: argparse.Namespace) -> int:
    from learner.rig.session import RigError
    from learner.rig.taps import Thresholds, tap_health

    if not 0 <= args.dead_std < args.noisy_std:
        raise ConfigError("give 0 <= --dead-std < --noisy-std")
    rig = _read_rig(args.rig) if args.rig else None
    with _session(args, lease=True) as session:
        result, cp = _measure_unforced(args, session)
    limits = None
    if rig is not None:
        if result.calibration_hash != rig.calibration_hash():
            raise RigError(
                f"--rig {args.rig} is not the loop's rig file (calibration hash differs); "
                "give the file the loop was started with, or leave --rig out"
            )
        scale, bias = rig.cp_calibration(result.q_pa if result.q_pa > 0 else 1.0)
        limits = [
            tuple(sorted((a * s.min_v + b, a * s.max_v + b)))
            for a, b, s in zip(scale, bias, rig.sensors, strict=True)
        ]
    health = tap_health(cp, Thresholds(dead_std=args.dead_std, noisy_std=args.noisy_std), limits)
    print(f"{cp.shape[1]} samples per tap ({args.seconds:g} s, valves OFF)")
    print("  tap      mean Cp     std Cp   NaN  at-limit  flags")
    for tap in health:
        print(
            f"  s{tap.tap:<3d} {tap.mean:+11.5f} {tap.std:10.5f} {tap.nan_count:5d} "
            f"{tap.saturated_count:9d}  {', '.join(tap.flags) or 'ok'}"
        )
    if not result.valid:
        print(f"the loop marked the measurement invalid: {'; '.join(result.invalid_reasons)}")
    flagged = [f"s{tap.tap} {'/'.join(tap.flags)}" for tap in health if tap.flags]
    if flagged:
        print(f"flagged: {', '.join(flagged)}")
        return 1
    print(f"all {len(health)} taps ok (dead below std {args.dead_std:g}, noisy above {args.noisy_std:g})")
    return 0


def _read_rig(path: str) -> Any:
    import tomllib

    from pydantic import ValidationError

    from learner.validation import format_validation_error
    from protocol.rig import RigConfig

    try:
        with open(path, "rb") as handle:
            return RigConfig.model_validate(tomllib.load(handle))
    except OSError as exc:
        raise ConfigError(f"--rig {path}: cannot read it ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"--rig {path} is not valid TOML: {exc}") from None
    except ValidationError as exc:
        raise ConfigError(
            f"--rig {path}: {format_validation_error(exc, unknown_hint='see rig.example.toml')}"
        ) from None
