"""``lgpc report CAMPAIGN``: PNG figures and an index.html, from the store and its traces alone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from learner.errors import StoreError
from learner.objective import describe
from learner.report import analysis as A
from learner.report import figures as F
from learner.report.commands import CommandGenerator
from learner.report.data import CampaignData, load_campaign
from learner.report.page import Section, Table, render_page
from learner.report.pareto_figure import pareto_section
from learner.report.sweep import SweepCase, best_case, read_sweep
from protocol.constants import strouhal

FIGURES = (
    "learning.png",
    "best_laws.png",
    "inputs.png",
    "map.png",
    "energetics.png",
    "pareto.png",
    "sensor_spectra.png",
    "coherence.png",
    "sweep.png",
)
SWEEP_META_KEY = "sweep_csv"
"""A store may name its sweep CSV in meta (a path, relative to the store's folder or absolute)."""


def write_report(store_path: str | Path, out_dir: str | Path, sweep_csv: str | Path | None = None) -> Path:
    """Write every figure and index.html for the campaign in ``store_path``; return the index.html path."""
    out = Path(out_dir)
    data = load_campaign(store_path)
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(f"cannot create the report directory {str(out)!r}: {exc.strerror}") from None
        sweep = _sweep(data, sweep_csv)
        return _write(data, out, sweep)
    finally:
        data.close()


def _sweep(data: CampaignData, sweep_csv: str | Path | None) -> list[SweepCase] | None:
    if sweep_csv is not None:
        return read_sweep(sweep_csv)
    named = data.meta.get(SWEEP_META_KEY)
    if not named:
        return None
    path = Path(named)
    if not path.is_absolute():
        path = data.path.parent / path
    return read_sweep(path)


def _write(data: CampaignData, out: Path, sweep: list[SweepCase] | None) -> Path:
    for name in FIGURES:
        (out / name).unlink(missing_ok=True)
    generator = CommandGenerator()
    learn = A.learning(data)
    best = A.best_laws(data, generator)
    ref = A.reference(data, sweep)
    sections = [
        _learning(learn, ref, out, data.meta),
        _best(best, ref, out),
        _inputs(data, out),
        _map(data, generator, out),
        _energetics(best, ref, out),
        pareto_section(data, best[0].law_hash if best else None, _reference_point(ref), out),
        _sensors(data, best, generator, out),
        _sweep_section(sweep, out),
        _timing_section(data, best),
    ]
    summary = _summary(data, learn, best, ref)
    index = out / "index.html"
    index.write_text(render_page(f"LGPC campaign {data.name}", summary, sections), encoding="utf-8")
    return index


def _reference_point(ref: A.Reference | None) -> tuple[str, float, float] | None:
    """b* of this campaign in the (J, C_mu) plane, when its energetics are known."""
    if ref is None or "c_mu" not in ref.energetics:
        return None
    return ref.label, ref.j, ref.energetics["c_mu"]


def _fmt(value: float | None, digits: int = 4) -> str:
    return "–" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def _summary(data: CampaignData, learn: A.Learning, best: list[A.BestLaw], ref: A.Reference | None) -> Table:
    table = Table(["", ""])
    table.add("campaign", f"{data.name} ({data.path})")
    description = str(data.config.get("description") or "")
    preset = data.preset or "–"
    if description.startswith(preset):
        table.add("preset", description)
    else:
        table.add("preset", f"{preset} — {description}" if description else preset)
    table.add("campaign seed", data.meta.get("campaign_seed", "–"))
    stop = f" (stopped: {data.stop_reason})" if data.stop_reason else ""
    table.add("generations", f"{len(data.generations)}{stop}")
    n_law = sum(1 for e in data.evaluations if e.kind == "law")
    table.add(
        "evaluations",
        f"{learn.total_evaluations} ({n_law} of laws, {learn.total_evaluations - n_law} baselines)",
    )
    table.add(
        "rig time", f"{learn.total_rig_time_s / 60:.1f} min (rest + settle + window of every evaluation)"
    )
    table.add(
        "distinct laws",
        f"{len({i.law_hash for i in data.individuals})} in {len(data.individuals)} individuals",
    )
    objective = str(data.config.get("objective", "J"))
    if objective != "J":
        gamma = float(data.config.get("energy", {}).get("gamma", 0.0))
        table.add("objective", f"{describe(objective, gamma)}: the ranking cost shown as J below")
    if best:
        b = best[0]
        spread = "" if b.cost_std is None else f" ± {b.cost_std:.4f}"
        table.add(
            "best J",
            f"{b.cost:.4f}{spread} over {b.n_evaluations} evaluations (generation {data.generations[-1]}, "
            f"rank {b.rank})",
        )
        table.add("best law", b.expression)
    else:
        table.add("best J", "no evaluated individual in the last generation")
    if ref is not None:
        table.add("J* periodic reference", f"{ref.j:.4f}: {ref.label} (from the {ref.source})")
        if best:
            table.add("best J − J*", f"{best[0].cost - ref.j:+.4f}")
    else:
        table.add("J* periodic reference", "unknown (no periodic-forcing law in the store; give a sweep CSV)")
    table.add(
        "software",
        f"{data.meta.get('software_version', '–')}, store created {data.meta.get('created_utc', '–')}",
    )
    return table


def _learning(learn: A.Learning, ref: A.Reference | None, out: Path, meta: dict[str, str]) -> Section:
    section = Section("Learning")
    if not learn.generations:
        section.paragraph("No generation has been ranked yet.", missing=True)
        return section
    F.plot_learning(learn, out / "learning.png", None if ref is None else ref.j)
    section.figure(
        "learning.png",
        (
            "(a) J of every evaluated individual against its rank in its generation (log J axis); "
            "individuals penalised without evaluation (constant command) are counted in the legend. (b) J "
            "of the best individual of each generation: mean of all its evaluations so far, error bar one "
            "standard deviation of those evaluations, grey numbers how many. (c) Evaluations per "
            "generation by purpose and the rig time they stand for, cumulative (rest + settle + window of "
            "each evaluation, as stored)."
        ),
    )
    table = Table(
        [
            "generation",
            "best J",
            "std",
            "evaluations of the best",
            "evaluations",
            "rig time (min)",
            "distinct commands / constant",
        ]
    )
    diversity = json.loads(meta.get("diversity", "{}"))
    for g in learn.generations:
        count = sum(learn.evaluations_by_generation.get(g.generation, {}).values())
        counts = diversity.get(str(g.generation))
        table.add(
            g.generation,
            _fmt(g.best_cost),
            _fmt(g.best_std),
            g.best_n,
            count,
            round(learn.rig_time_by_generation.get(g.generation, 0.0) / 60, 2),
            f"{counts['distinct_commands']} / {counts['constant']}" if counts else "–",
        )
    section.table(table)
    return section


def _best(best: list[A.BestLaw], ref: A.Reference | None, out: Path) -> Section:
    section = Section("The best laws")
    if not best:
        section.paragraph("The last generation has no evaluated individual.", missing=True)
        return section
    table = Table(
        [
            "",
            "rank",
            "law (simplified)",
            "laws with identical commands",
            "J",
            "std",
            "evaluations",
            "dominant St_H",
            "dominant f (Hz)",
            "duty cycle (%)",
            "command",
        ]
    )
    for b in best:
        table.add(
            b.label,
            b.rank,
            b.expression,
            _equivalents(b),
            round(b.cost, 4),
            _fmt(b.cost_std),
            b.n_evaluations,
            _fmt(None if b.dominant_hz is None else strouhal(b.dominant_hz), 2),
            _fmt(b.dominant_hz, 1),
            round(100 * b.duty, 1),
            b.command_source,
        )
    if ref is not None:
        table.add("b*", "–", ref.label, "–", round(ref.j, 4), "–", "–", "–", "–", "–", ref.source)
    section.table(table)
    F.plot_best_laws(best, ref, out / "best_laws.png")
    section.figure(
        "best_laws.png",
        (
            "(a) Welch power spectral density of the command b of each distinct actuation among the "
            "top-ranked individuals of the last generation (laws whose commands are identical on a common "
            "sensor trace are grouped), and of the periodic reference b* when known. (b) One period of "
            "each command from a rising edge: the common period of the harmonics read for laws of "
            "harmonics only, one dominant period otherwise. Duty cycles are the mean of the command shown."
        ),
    )
    return section


def _equivalents(law: A.BestLaw) -> str:
    """The other laws of a group, the first few by expression and the rest counted."""
    if not law.n_equivalents:
        return "–"
    more = law.n_equivalents - len(law.equivalents)
    return "; ".join(law.equivalents) + (f" (and {more} more)" if more else "")


def _inputs(data: CampaignData, out: Path) -> Section:
    section = Section("Which inputs the evolution picks")
    if not data.generations:
        section.paragraph("No generation has been ranked yet.", missing=True)
        return section
    usage = A.input_usage(data)
    F.plot_inputs(usage.inputs, usage.shares, usage.costs, out / "inputs.png")
    section.figure(
        "inputs.png",
        (
            "(a) Per generation, the percentage of individuals whose effective law (non-effective "
            "instructions removed) reads each input. (b) The J of every evaluated individual plotted at "
            "each input its effective law reads."
        ),
    )
    return section


def _map(data: CampaignData, generator: CommandGenerator, out: Path) -> Section:
    section = Section("Map of the laws")
    law_map = A.law_map(data, generator)
    if law_map is None:
        section.paragraph(
            "Fewer than three evaluated individuals with a stored sensor trace: no map.", missing=True
        )
        return section
    F.plot_map(law_map, out / "map.png")
    left = (
        f" {law_map.left_out} individuals were left out (penalised without evaluation, or no trace)."
        if law_map.left_out
        else ""
    )
    section.figure(
        "map.png",
        (
            "Classical multidimensional scaling of every evaluated individual of the campaign. D_lm^2 = "
            "the mean squared difference of the commands of laws l and m, each regenerated by the kernel "
            "on the short sensor traces of both laws (after the 0.2 s filter warm-up), plus alpha |J_l - "
            "J_m|, alpha the ratio of the largest command difference to the largest J difference (paper "
            "section 3.5). Colour: percentile rank (the share of individuals it equals or beats). Numbered"
            f" cells: k-means clusters ordered by mean J, with their Voronoi cells.{left}"
        ),
    )
    table = Table(["cluster", "individuals", "mean J", "best J"])
    for k in range(law_map.clusters.centroids.shape[0]):
        members = law_map.costs[law_map.clusters.labels == k]
        table.add(k + 1, int(members.size), round(float(members.mean()), 4), round(float(members.min()), 4))
    section.table(table)
    return section


def _energetics(best: list[A.BestLaw], ref: A.Reference | None, out: Path) -> Section:
    section = Section("Energetics")
    rows = [(f"{b.label} {b.expression}", b.energetics) for b in best if "c_mu" in b.energetics]
    if ref is not None and "c_mu" in ref.energetics:
        rows.append((ref.label, ref.energetics))
    if not rows:
        section.paragraph(
            "No simulated-plant energetics in these evaluations (rig results carry none).", missing=True
        )
        return section
    table = Table(["law", "J", "C_mu (1e-3)", "C_D", "drag change (%)", "A_e", "P_s"])
    for name, e in rows:
        drag = F.drag_change_percent(e)
        table.add(
            name,
            _fmt(e.get("j")),
            _fmt(1e3 * e["c_mu"], 3),
            _fmt(e.get("drag_coefficient")),
            _fmt(drag, 2),
            _fmt(e.get("actuation_efficiency"), 3),
            _fmt(e.get("power_saving"), 4),
        )
    section.table(table)
    F.plot_energetics(rows, out / "energetics.png")
    section.figure(
        "energetics.png",
        (
            "Means over each law's evaluations on the simulated plant: J, the momentum coefficient C_mu, "
            "the drag change C_D^f/C_D^u - 1, the actuation efficiency A_e and the power saving P_s of "
            "paper equation 4.1 (the sign of the drag change is kept, so a drag increase gives negative "
            "A_e and P_s)."
        ),
    )
    return section


def _sensors(data: CampaignData, best: list[A.BestLaw], generator: CommandGenerator, out: Path) -> Section:
    section = Section("Sensor response")
    response = A.sensor_response(data, best[0] if best else None, generator)
    if response is None:
        section.paragraph(
            "No trace of the best law together with an unforced (baseline) trace.", missing=True
        )
        return section
    forced = f"with {response.label} ({response.forced_kind} trace, evaluation {response.forced_idx})"
    F.plot_sensor_spectra(response, out / "sensor_spectra.png", forced)
    section.figure(
        "sensor_spectra.png",
        (
            "Welch spectra of the pressure taps s1..s4 on the symmetry line y = 0 (top to bottom), "
            f"unforced (the baseline trace) and {forced}; the red line marks the command's dominant "
            "frequency."
        ),
    )
    F.plot_coherence(response, out / "coherence.png")
    section.figure(
        "coherence.png",
        (
            "Amplitude of the spectral coherence |G_b,Cp| / sqrt(G_b G_Cp) between the command of "
            f"{response.label} and each symmetry-line tap over the same trace (paper equation 5.2)."
        ),
    )
    return section


def _sweep_section(sweep: list[SweepCase] | None, out: Path) -> Section:
    section = Section("Periodic forcing sweep")
    if not sweep:
        section.paragraph(
            "No sweep: run `lgpc sweep --csv FILE` and pass the CSV to the report.", missing=True
        )
        return section
    F.plot_sweep(sweep, out / "sweep.png")
    section.figure(
        "sweep.png",
        (
            "Periodic forcing: (a) J and (b) C_mu against St_H by duty cycle, mean ± standard deviation "
            "over the sweep's seeds; lines join the duty cycles up to 40 %, as in the paper; the red ring "
            "is the best case."
        ),
    )
    best = best_case(sweep)
    table = Table(["best case", "St_H", "duty (%)", "J*", "std", "C_mu (1e-3)"])
    table.add(
        f"{best.on_samples} of {best.period} samples ON",
        round(best.st_h, 3),
        round(100 * best.duty, 1),
        round(best.j_mean, 4),
        round(best.j_std, 4),
        round(1e3 * best.c_mu_mean, 3),
    )
    section.table(table)
    return section


def _timing_section(data: CampaignData, best: list[A.BestLaw]) -> Section:
    """Tick timing of the windows: the campaign's and each best law's (learner.timing)."""
    from learner.store import CampaignStore
    from learner.timing import campaign_timing, law_timings

    section = Section("Timing of the evaluation windows")
    store = CampaignStore(data.path, create=False)
    try:
        overall = campaign_timing(store)
        per_law = law_timings(store, [b.law_hash for b in best])
    finally:
        store.close()
    if overall is None:
        section.paragraph("No window was measured.", missing=True)
        return section
    table = Table(
        ["", "windows", "rejected", "lateness p99.9 (us, worst)", "lateness max (us)", "missed", "clock"]
    )
    rows = [("every window", overall)] + [
        (b.label, per_law[b.law_hash]) for b in best if b.law_hash in per_law
    ]
    for label, t in rows:
        table.add(
            label,
            t.windows,
            t.rejected,
            round(t.lateness_p999_max_us),
            round(t.lateness_max_us),
            t.missed_deadlines,
            t.clock,
        )
    section.paragraph(
        "Rejected windows were invalid (missed deadlines, late samples, bad sensors) and re-run; "
        "lateness is the loop's wake-up lateness per tick, worst p99.9 over the windows."
    )
    section.table(table)
    return section
