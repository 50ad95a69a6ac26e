"""The learner's subcommands behind ``lgpc`` (argument parsing and clear errors, no tracebacks)."""

from __future__ import annotations

import argparse
import importlib
import shlex
import signal
import sqlite3
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from learner.errors import ConfigError, LearnerError, StoreError


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors with exit status 2 and a hint, as argparse does."""


def build_parser() -> argparse.ArgumentParser:
    """Every subcommand and option of ``lgpc`` (the loop's own options live in ``lgpc loop --help``)."""
    parser = _Parser(prog="lgpc", description="Linear genetic programming control of an Ahmed-body wake.")
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    parser.add_argument(
        "--log-json", action="store_true", default=None, help="JSON log lines even on a terminal"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    campaign = sub.add_parser("campaign", help="run or resume a headless campaign on the simulated plant")
    _config_options(campaign)
    where = campaign.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="local process pool of N workers")
    where.add_argument(
        "--dask", metavar="ADDRESS", help="Dask scheduler address, or 'local' for a LocalCluster"
    )
    campaign.add_argument("--dask-workers", type=int, default=2, metavar="N", help="workers of --dask local")
    _store_options(campaign)

    learn = sub.add_parser("learn", help="run or resume a campaign against one or several loops")
    learn.add_argument(
        "--loop",
        action="append",
        required=True,
        metavar="tcp://HOST:PORT",
        help="a loop process to evaluate on (repeat for several rigs)",
    )
    _config_options(learn)
    learn.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to wait for each loop's welcome",
    )
    _store_options(learn)

    demo = sub.add_parser(
        "demo", help="a short SIMFF campaign through a simulated loop process, then J vs J*"
    )
    demo.add_argument("--population", type=int, default=30)
    demo.add_argument("--generations", type=int, default=5)
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument(
        "--store", metavar="FILE", help="keep the campaign store here (default: a temporary file)"
    )
    demo.add_argument(
        "--sweep-seeds", type=int, default=3, metavar="N", help="seeds per case of the J* sweep"
    )
    demo.add_argument("--no-progress", action="store_true")

    config = sub.add_parser("config", help="print the default TOML of a preset")
    config.add_argument("--preset", required=True, metavar="NAME")
    config.add_argument("--out", metavar="FILE", help="write it to FILE instead of stdout")

    export = sub.add_parser("export", help="write evaluations/individuals/rankings CSV and laws JSON")
    export.add_argument("campaign", metavar="CAMPAIGN", help="the campaign's store file")
    export.add_argument("--out", required=True, metavar="DIR")
    export.add_argument(
        "--salvage",
        action="store_true",
        help="for a damaged store: copy every row still readable to DIR/salvaged.sqlite, then export that",
    )

    report = sub.add_parser("report", help="figures and index.html of a campaign")
    report.add_argument("campaign", metavar="CAMPAIGN", help="the campaign's store file")
    report.add_argument("--out", metavar="DIR", help="default: CAMPAIGN's name with -report")
    report.add_argument("--sweep", metavar="CSV", help="an `lgpc sweep --csv` file to show with the campaign")

    status = sub.add_parser("status", help="generations, best laws and runs of a campaign store")
    status.add_argument("campaign", metavar="CAMPAIGN")
    status.add_argument("--top", type=int, default=5)

    sub.add_parser(
        "sweep", help="the periodic-forcing reference (SIPF) on the simulated plant (lgpc sweep --help)",
        add_help=False,
    )
    sub.add_parser("loop", help="the 2 kHz loop process (see lgpc loop --help)", add_help=False)
    sub.add_parser("valves-off", help="drive every valve line OFF through the DAQ", add_help=False)
    return parser


def _config_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--preset", metavar="NAME", help="SIPF, SIMFF, SIMO, SISO, generalized, MIMFF, MIMO, MISO"
    )
    parser.add_argument(
        "--config", metavar="FILE", help="TOML overriding the preset (lgpc config --preset NAME)"
    )


def _store_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--store",
        required=True,
        metavar="FILE",
        help="the campaign's SQLite file (resumed if it exists)",
    )
    parser.add_argument("--seed", type=int, metavar="N", help="campaign seed (default: the store's, else 0)")
    parser.add_argument("--no-progress", action="store_true", help="no live display, log lines only")
    parser.add_argument("--no-render", action="store_true", help="leave expressions to export/report")


def _interrupt(signum: int, frame: object) -> None:
    """SIGTERM ends a campaign like Ctrl-C: stores closed, loops told ``bye``; resumable."""
    raise KeyboardInterrupt


def run(argv: Sequence[str]) -> int:
    """Parse and dispatch; a LearnerError becomes one clear message and exit status 2."""
    if argv and argv[0] == "sweep":
        return _sweep(list(argv[1:]))
    parser = build_parser()
    args = parser.parse_args(list(argv))
    from learner.logs import configure_logging

    configure_logging(args.log_level, True if args.log_json else None)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    handlers = {
        "campaign": _campaign,
        "learn": _learn,
        "demo": _demo,
        "config": _config,
        "export": _export,
        "report": _report,
        "status": _status,
    }
    try:
        return int(handlers[args.command](args, list(argv)))
    except LearnerError as exc:
        print(f"lgpc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except sqlite3.DatabaseError as exc:
        store = getattr(args, "store", None) or getattr(args, "campaign", None) or "the campaign store"
        print(
            f"lgpc {args.command}: error: campaign store {store!r} failed while reading ({exc}); restore it "
            f"from a backup, or save what can be read with `lgpc export --salvage {store} --out DIR`",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"lgpc {args.command}: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)


# ----- campaigns ----------------------------------------------------------------------------


def _resolve(args: argparse.Namespace) -> tuple[Any, int]:
    """The campaign's config and seed: from the options, or from an existing store to resume."""
    import json

    from learner.config import load_config, validate_config
    from learner.store import stored_meta

    stored = stored_meta(Path(args.store))
    if args.preset is None and args.config is None:
        if "config_json" not in stored:
            raise ConfigError("give --preset NAME or --config FILE (or --store of a campaign to resume)")
        config = validate_config(
            json.loads(stored["config_json"]), f"the configuration stored in {args.store}"
        )
    else:
        config = load_config(args.config, args.preset)
    if args.seed is not None:
        seed = args.seed
    elif "campaign_seed" in stored:
        seed = int(stored["campaign_seed"])
    else:
        seed = 0
    if seed < 0:
        raise ConfigError(f"--seed {seed}: give a non-negative integer")
    return config, seed


def _run_campaign(args: argparse.Namespace, argv: list[str], config: Any, seed: int, evaluator: Any) -> int:
    from learner.engine import Campaign
    from learner.export import best_laws
    from learner.logs import get_logger
    from learner.progress import CampaignProgress
    from learner.store import CampaignStore

    log = get_logger("lgpc")
    store = CampaignStore(args.store, durable=evaluator.durable)
    try:
        with CampaignProgress(config, enabled=False if args.no_progress else None) as progress:
            campaign = Campaign(
                config,
                seed,
                store,
                evaluator,
                command=shlex.join(["lgpc", *argv]),
                on_outcome=progress.outcome,
                on_generation=progress.generation_done,
                on_generation_start=progress.generation_started,
                render_expressions=not args.no_render,
            )
            log.info(
                "campaign_started",
                store=str(args.store),
                preset=config.preset,
                seed=seed,
                evaluator=evaluator.description,
                recorded=len(campaign.ledger.recorded),
            )
            result = campaign.run()
        log.info(
            "campaign_stopped",
            reason=result.stop_reason,
            generations=result.generations,
            evaluations=result.evaluations,
            best_j=result.best_cost,
            best_law=result.best_hash,
        )
        print(f"campaign {args.store}: {result.stop_reason}; {result.evaluations} evaluations")
        _print_best(best_laws(store, 5))
    finally:
        store.close()
        evaluator.close()
    return 0


def _print_best(rows: list[dict[str, Any]], reference: float | None = None) -> None:
    if not rows:
        print("no ranked law yet")
        return
    print(f"best laws of generation {rows[0]['generation']}:")
    for row in rows:
        spread = "" if row["cost_std"] is None else f" +- {row['cost_std']:.4f}"
        expression = row["simplified_expression"] or row["exact_expression"] or row["law_hash"]
        versus = "" if reference is None else f"  (J - J* = {row['cost'] - reference:+.4f})"
        print(
            f"  {row['rank']:3d}. J = {row['cost']:.4f}{spread} over {row['n_evaluations']} evaluations"
            f"{versus}  {expression}"
        )


def _campaign(args: argparse.Namespace, argv: list[str]) -> int:
    config, seed = _resolve(args)
    if args.workers is not None:
        from learner.evaluators.pool import PoolEvaluator

        evaluator: Any = PoolEvaluator(args.workers)
    elif args.dask is not None:
        from learner.evaluators.dask_cluster import DaskEvaluator

        evaluator = DaskEvaluator(args.dask, args.dask_workers)
    else:
        from learner.evaluators.inprocess import InProcessEvaluator

        evaluator = InProcessEvaluator()
    return _run_campaign(args, argv, config, seed, evaluator)


def _learn(args: argparse.Namespace, argv: list[str]) -> int:
    config, seed = _resolve(args)
    from learner.evaluators.loop import LoopEvaluator

    evaluator = LoopEvaluator(args.loop, connect_timeout_s=args.connect_timeout)
    return _run_campaign(args, argv, config, seed, evaluator)


def _demo(args: argparse.Namespace, argv: list[str]) -> int:
    from learner.demo import run_demo

    return run_demo(
        population=args.population,
        generations=args.generations,
        seed=args.seed,
        store=args.store,
        sweep_seeds=args.sweep_seeds,
        progress=not args.no_progress,
    )


# ----- files --------------------------------------------------------------------------------


def _config(args: argparse.Namespace, argv: list[str]) -> int:
    from learner.presets import preset_toml

    text = preset_toml(args.preset)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.out).write_text(text)
    except OSError as exc:
        raise ConfigError(f"cannot write {args.out!r}: {exc.strerror}") from None
    print(f"wrote {args.out}")
    return 0


def _export(args: argparse.Namespace, argv: list[str]) -> int:
    from learner.export import export_campaign, salvage_campaign

    if args.salvage:
        salvaged = salvage_campaign(args.campaign, args.out)
        for table, (kept, lost) in salvaged.counts.items():
            print(f"{table}: {kept} rows salvaged" + (f", about {lost} unreadable" if lost else ""))
        print(f"salvaged store: {salvaged.path}")
        source = str(salvaged.path)
    else:
        source = args.campaign
    for name, path in export_campaign(source, args.out).items():
        print(f"{name}: {path}")
    return 0


def _report(args: argparse.Namespace, argv: list[str]) -> int:
    if not Path(args.campaign).is_file():
        raise StoreError(f"campaign store {args.campaign!r} does not exist")
    try:
        write_report: Any = importlib.import_module("learner.report").write_report
    except (ImportError, AttributeError) as exc:
        raise LearnerError(f"reports are not available in this installation ({exc})") from None
    out = args.out or str(Path(args.campaign).with_suffix("")) + "-report"
    written = write_report(args.campaign, out, args.sweep) if args.sweep else write_report(args.campaign, out)
    print(f"report: {written if written is not None else out}")
    return 0


def _status(args: argparse.Namespace, argv: list[str]) -> int:
    from learner.export import best_laws
    from learner.store import CampaignStore

    store = CampaignStore(args.campaign, create=False)
    try:
        meta = store.meta()
        generations = store.query(
            "SELECT generation, best_cost, n_evaluations FROM generations WHERE ranked_utc IS NOT NULL"
            " ORDER BY generation"
        )
        stops = store.query("SELECT generation, reason FROM stops ORDER BY generation DESC LIMIT 1")
        runs = store.query("SELECT COUNT(*) AS n, COALESCE(SUM(elapsed_s), 0) AS s FROM runs")[0]
        print(
            f"campaign {args.campaign}: preset {meta.get('preset') or '-'}, "
            f"seed {meta.get('campaign_seed')}, "
            f"{runs['n']} runs, {runs['s']:.1f} s"
        )
        for row in generations:
            print(
                f"  generation {row['generation']}: best J {row['best_cost']:.4f}, "
                f"{row['n_evaluations']} evaluations so far"
            )
        if stops:
            print(f"stopped after generation {stops[0]['generation']}: {stops[0]['reason']}")
        from learner.engine import pending_expressions

        best = best_laws(store, args.top)
        rendered = pending_expressions(store, [row["law_hash"] for row in best])
        for law in best:
            if law["law_hash"] in rendered:
                law["exact_expression"], law["simplified_expression"] = rendered[law["law_hash"]]
        _print_best(best)
    finally:
        store.close()
    return 0


def _sweep(argv: list[str]) -> int:
    """``lgpc sweep ...``: handed to sim_plant.sweep with its own options (``lgpc sweep --help``)."""
    try:
        run_sweep_cli: Any = importlib.import_module("sim_plant.sweep").run_sweep_cli
    except (ImportError, AttributeError) as exc:
        print(f"lgpc sweep: error: the periodic-forcing sweep is not available ({exc})", file=sys.stderr)
        return 2
    return int(run_sweep_cli(argv) or 0)
