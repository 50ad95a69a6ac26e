"""``python -m rt_loop loop ...`` (the ``lgpc loop`` process) and ``python -m rt_loop valves-off ...``.

Exit status: 0 after a clean stop, 1 after a crash or the companion's loss (valves were driven
OFF first), 2 for a configuration error or a spool/trace directory that cannot be written,
3 when the DAQ is missing or failed to open.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import structlog
from pydantic import ValidationError

from hw_drivers.base import DaqBackend, DaqError, DaqNotFoundError
from protocol.rig import RigConfig
from rt_loop.daemon.config import LoopConfig, load_loop_config

EXIT_OK = 0
EXIT_CRASH = 1
EXIT_CONFIG = 2
EXIT_DAQ = 3

_FLAG_KEYS: dict[str, str] = {
    "rig": "rig_file",
    "daq": "daq",
    "endpoint": "endpoint",
    "rest_s": "rest_s",
    "settle_s": "settle_s",
    "window_s": "window_s",
    "min_baseline_window_s": "min_baseline_window_s",
    "spool_dir": "spool_dir",
    "trace_dir": "trace_dir",
    "seed": "sim_seed",
    "plant_file": "sim_plant_file",
    "plant_variant": "sim_variant",
    "cpu": "cpu",
    "lease_timeout_s": "lease_timeout_s",
    "heartbeat_interval_s": "heartbeat_interval_s",
    "ready_file": "ready_file",
    "log_level": "log_level",
}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lgpc", description="The lgpc real-time loop (one per rig).")
    commands = parser.add_subparsers(dest="command", required=True)
    loop = commands.add_parser("loop", help="run the 2 kHz loop daemon")
    loop.add_argument("--config", type=Path, help="TOML file; its [loop] table sets LoopConfig keys")
    loop.add_argument("--rig", type=Path, help="rig configuration TOML (RigConfig)")
    loop.add_argument("--daq", choices=("sim", "nidaqmx"), help="DAQ back end (default sim)")
    loop.add_argument("--endpoint", help="ROUTER bind address (default tcp://127.0.0.1:5560; port * = any)")
    loop.add_argument("--unpaced", action="store_true", help="simulated plant as fast as possible, no clock")
    loop.add_argument(
        "--no-realtime", action="store_true", help="do not ask for SCHED_FIFO, affinity, mlockall"
    )
    loop.add_argument("--cpu", type=int, help="CPU to pin the loop to (default: the last one)")
    loop.add_argument("--rest-s", type=float, help="valves-OFF rest before each evaluation, s")
    loop.add_argument("--settle-s", type=float, help="default settle time, s")
    loop.add_argument("--window-s", type=float, help="default measurement window, s")
    loop.add_argument("--min-baseline-window-s", type=float, help="shortest baseline window accepted, s")
    loop.add_argument("--spool-dir", type=Path, help="directory of unacknowledged results")
    loop.add_argument("--trace-dir", type=Path, help="directory of HDF5 traces")
    loop.add_argument("--seed", type=int, help="simulated plant seed")
    loop.add_argument("--plant-file", type=Path, help="sim_plant configuration TOML")
    loop.add_argument("--plant-variant", help="named plant variant in --plant-file")
    loop.add_argument("--lease-timeout-s", type=float, help="lease lapses after this much client silence, s")
    loop.add_argument("--heartbeat-interval-s", type=float, help="heartbeat period, s")
    loop.add_argument("--ready-file", type=Path, help="write the bound endpoint here once ready")
    loop.add_argument("--log-level", choices=("debug", "info", "warning", "error"))
    loop.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any LoopConfig key (value parsed as JSON when it parses, else a string); repeatable",
    )
    loop.add_argument("--print-config", action="store_true", help="print the merged configuration and exit")
    loop.add_argument(
        "--check-realtime",
        action="store_true",
        help="measure this host's empty loop (--check-seconds) and say which window settings it holds",
    )
    loop.add_argument("--check-seconds", type=float, default=30.0, help="how long --check-realtime measures")
    off = commands.add_parser("valves-off", help="drive every valve line OFF through the DAQ and exit")
    off.add_argument("--rig", type=Path, help="rig configuration TOML (default rig if omitted)")
    off.add_argument("--daq", choices=("sim", "nidaqmx"), default="nidaqmx")
    return parser


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    for flag, key in _FLAG_KEYS.items():
        value = getattr(args, flag, None)
        if value is not None:
            overrides[key] = value
    if args.unpaced:
        overrides["paced"] = False
    if args.no_realtime:
        overrides["realtime"] = False
    for item in args.set:
        key, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"--set {item!r}: write KEY=VALUE")
        try:
            overrides[key.strip()] = json.loads(text)
        except json.JSONDecodeError:
            overrides[key.strip()] = text
    return overrides


def load_rig(path: Path | None) -> RigConfig:
    """The rig file, or the default rig."""
    return RigConfig.model_validate({}) if path is None else RigConfig.from_toml(path)


def make_daq(config: LoopConfig, rig: RigConfig) -> DaqBackend:
    """The configured back end, constructed (not started)."""
    if config.daq == "nidaqmx":
        from hw_drivers.nidaqmx_daq import NidaqmxDaq

        return NidaqmxDaq(rig)
    from hw_drivers.sim_daq import SimulatedDaq
    from sim_plant.config import load_plant_config

    plant = load_plant_config(config.sim_plant_file, config.sim_variant)
    return SimulatedDaq(
        rig, plant_config=plant, seed=config.sim_seed, multi_input=config.sim_multi_input, paced=config.paced
    )


def _config_error(exc: BaseException) -> int:
    if isinstance(exc, ValidationError):
        from protocol.validation import format_validation_error

        rig = exc.title == "RigConfig"
        hint = "see systemd/rig.example.toml" if rig else "lgpc loop --print-config lists every key"
        where = "rig file" if rig else "loop configuration"
        message = f"{where}: {format_validation_error(exc, unknown_hint=hint)}"
    elif isinstance(exc, OSError) and exc.filename:
        message = f"cannot read {exc.filename}: {exc.strerror}"
    else:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    print(f"lgpc loop: configuration error: {message}", file=sys.stderr)
    return EXIT_CONFIG


def run_loop(args: argparse.Namespace) -> int:
    """Load and check everything, then run the daemon until a signal stops it."""
    try:
        config = load_loop_config(args.config, _overrides(args))
        rig = load_rig(config.rig_file)
    except (ValidationError, ValueError, OSError) as exc:
        return _config_error(exc)
    if args.check_realtime:
        from rt_loop.daemon.realtime_check import print_check

        return print_check(config, args.check_seconds)
    if args.print_config:
        print(
            json.dumps({"loop": config.model_dump(mode="json"), "rig": rig.model_dump(mode="json")}, indent=2)
        )
        return EXIT_OK
    from rt_loop.daemon import sd_notify
    from rt_loop.daemon.companion import CompanionError
    from rt_loop.daemon.logs import configure_logging
    from rt_loop.daemon.loop import LoopDaemon
    from rt_loop.daemon.spool import StorageError, check_writable

    try:
        check_writable(config.spool_dir, "spool directory", "--spool-dir")
        check_writable(config.trace_dir, "trace directory", "--trace-dir")
    except StorageError as exc:
        print(f"lgpc loop: {exc}", file=sys.stderr)
        return EXIT_CONFIG

    configure_logging(config.log_level)
    try:
        daq = make_daq(config, rig)
    except (DaqError, ValueError) as exc:
        print(f"lgpc loop: {exc}", file=sys.stderr)
        return EXIT_DAQ
    daemon = LoopDaemon(config, rig, daq, notify=sd_notify.notify, watchdog_s=sd_notify.watchdog_interval_s())
    daemon.install_signal_handlers()
    status = EXIT_OK
    try:
        daemon.start()
        daemon.run()
    except DaqNotFoundError as exc:
        print(f"lgpc loop: {exc}", file=sys.stderr)
        status = EXIT_DAQ
    except DaqError as exc:
        print(f"lgpc loop: the DAQ failed: {exc}", file=sys.stderr)
        status = EXIT_DAQ
    except CompanionError as exc:
        print(f"lgpc loop: cannot serve clients: {exc}", file=sys.stderr)
        status = EXIT_CRASH
    except StorageError as exc:
        print(f"lgpc loop: {exc}", file=sys.stderr)
        status = EXIT_CONFIG
    except Exception:
        structlog.get_logger("rt_loop").exception("loop_failed")
        status = EXIT_CRASH
    finally:
        signal.alarm(max(1, round(config.shutdown_timeout_s)))
        daemon.shutdown()
        signal.alarm(0)
    if daemon.companion_lost and status == EXIT_OK:
        print(f"lgpc loop: {daemon.stop_reason}; the valves are OFF, exiting 1", file=sys.stderr)
        status = EXIT_CRASH
    return status


def valves_off(args: argparse.Namespace) -> int:
    """All valve lines OFF now (systemd ExecStopPost runs this however the loop stopped)."""
    try:
        rig = load_rig(args.rig)
    except (ValidationError, ValueError, OSError) as exc:
        return _config_error(exc)
    try:
        if args.daq == "nidaqmx":
            from hw_drivers.nidaqmx_daq import drive_valves_off

            drive_valves_off(rig)
        else:
            from hw_drivers.sim_daq import SimulatedDaq

            daq = SimulatedDaq(rig)
            daq.start()
            daq.safe_state()
            daq.close()
    except DaqError as exc:
        print(f"lgpc valves-off: {exc}", file=sys.stderr)
        return EXIT_DAQ
    print(f"valve lines {', '.join(rig.valve_lines)} OFF ({args.daq})")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m rt_loop``."""
    args = _parser().parse_args(argv)
    if args.command == "loop":
        return run_loop(args)
    return valves_off(args)


if __name__ == "__main__":
    sys.exit(main())
