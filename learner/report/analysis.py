"""The numbers behind every figure and table of a report, computed from a loaded campaign."""

from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from learner.report.commands import CommandGenerator, command_signal, comparison_start, driven_lines
from learner.report.data import CampaignData, Individual, LawInfo, Trace
from learner.report.inputs import costs_by_input, input_shares
from learner.report.mds import (
    DEFAULT_CLUSTERS,
    Clusters,
    classical_mds,
    cluster,
    command_term,
    penalty_coefficient,
    percentile_rank,
    squared_distances,
)
from learner.report.spectra import dominant_frequency, duty_cycle, period_start, psd
from learner.report.sweep import SweepCase, best_case
from protocol.constants import N_SENSORS, SAMPLE_RATE_HZ, strouhal

TOP_ACTUATIONS = 4
"""Distinct actuations of the last generation shown (the paper's b^1..b^4)."""
MAX_EQUIVALENTS_SHOWN = 5
"""Expressions listed per group of laws with identical commands (the rest are counted)."""
MAX_PERIOD_SAMPLES = 400
"""Longest 'one period' drawn (0.2 s); longer common periods are cut there."""
MAX_MAP_LAWS = 250
"""Distinct laws in the map at most, the paper's N (laws^2 kernel runs over a short trace)."""
SYMMETRY_SENSORS = (0, 1, 2, 3)
"""s1..s4, the taps on the symmetry line y = 0, top to bottom."""
ENERGETIC_KEYS = (
    "c_mu",
    "drag_coefficient",
    "drag_coefficient_unforced",
    "delta_drag_coefficient",
    "actuation_efficiency",
    "power_saving",
)


def law_expression(info: LawInfo) -> str:
    """The simplified expression the store rendered, else rendered now (never written back)."""
    if info.simplified_expression:
        return info.simplified_expression
    try:
        from learner.lgp.rendering import shared_renderer

        return shared_renderer().simplified(info.law).text
    except Exception:  # display only: fall back to the exact text or the hash
        return info.exact_expression or info.law_hash[:12]


# ----- learning ----------------------------------------------------------------------------


@dataclass(frozen=True)
class GenerationLearning:
    """One generation: J of its evaluated individuals by rank, its best and the evaluations it used."""

    generation: int
    ranks: NDArray[np.int64]
    costs: NDArray[np.float64]
    n_penalized: int
    best_cost: float | None
    best_std: float | None
    best_n: int


@dataclass(frozen=True)
class Learning:
    """Learning curves and the evaluation budget."""

    generations: list[GenerationLearning]
    evaluations_by_generation: dict[int, Counter[str]]
    rig_time_by_generation: dict[int, float]

    @property
    def total_evaluations(self) -> int:
        """Every evaluation committed (baselines and re-runs included)."""
        return sum(sum(c.values()) for c in self.evaluations_by_generation.values())

    @property
    def total_rig_time_s(self) -> float:
        """Rest + settle + window summed over every evaluation."""
        return float(sum(self.rig_time_by_generation.values()))


def learning(data: CampaignData) -> Learning:
    """J against rank per generation, the best J with its spread, evaluations and rig time."""
    rows = []
    for g in data.generations:
        members = data.generation(g)
        evaluated = [m for m in members if m.evaluated]
        best = members[0] if members and members[0].evaluated else None
        rows.append(
            GenerationLearning(
                g,
                np.array([m.rank for m in evaluated], dtype=np.int64),
                np.array([m.cost for m in evaluated]),
                len(members) - len(evaluated),
                None if best is None else best.cost,
                None if best is None else best.cost_std,
                0 if best is None else best.n_evaluations,
            )
        )
    counts: dict[int, Counter[str]] = {}
    rig: dict[int, float] = {}
    for e in data.evaluations:
        counts.setdefault(e.generation, Counter())[e.purpose] += 1
        rig[e.generation] = rig.get(e.generation, 0.0) + e.rig_time_s
    return Learning(rows, dict(sorted(counts.items())), dict(sorted(rig.items())))


# ----- best laws ---------------------------------------------------------------------------


@dataclass
class BestLaw:
    """One distinct actuation of the last generation: its law, cost, command and spectrum."""

    label: str
    law_hash: str
    expression: str
    equivalents: list[str]
    """Expressions of other laws with the same commands (the first MAX_EQUIVALENTS_SHOWN)."""
    n_equivalents: int
    rank: int
    cost: float
    cost_std: float | None
    n_evaluations: int
    harmonic_only: bool
    command: NDArray[np.float64]
    command_source: str
    frequency_hz: NDArray[np.float64]
    spectrum: NDArray[np.float64]
    dominant_hz: float | None
    duty: float
    period_samples: int
    period_lines: NDArray[np.float64]
    """One period of each driven line (period x 1, or period x 4 for independent edges)."""
    energetics: dict[str, float] = field(default_factory=dict)


@dataclass
class Reference:
    """The periodic-forcing reference b*: its J*, where it comes from, its command and energetics."""

    label: str
    j: float
    source: str
    command: NDArray[np.float64] | None
    energetics: dict[str, float] = field(default_factory=dict)
    frequency_hz: NDArray[np.float64] | None = None
    spectrum: NDArray[np.float64] | None = None


def _mean_energetics(data: CampaignData, law_hash: str) -> dict[str, float]:
    values: dict[str, list[float]] = {}
    for e in data.evaluations_of(law_hash):
        for key in ENERGETIC_KEYS:
            if key in e.result.diagnostics:
                values.setdefault(key, []).append(float(e.result.diagnostics[key]))
        if e.j is not None:
            values.setdefault("j", []).append(e.j)
    return {key: float(np.mean(v)) for key, v in values.items()}


def _law_trace(data: CampaignData, law_hash: str) -> Trace | None:
    """The law's own recorded trace: a full one (latest) if kept, else its earliest short one."""
    fulls = [e.idx for e in data.evaluations_of(law_hash) if (e.idx, "full") in data.trace_index]
    if fulls:
        return data.trace(fulls[-1], "full")
    idx = data.first_trace_idx(law_hash, "short")
    return None if idx is None else data.trace(idx, "short")


def _period(info: LawInfo, dominant_hz: float | None) -> int:
    if info.reads_only_harmonics and info.inputs_read:
        from learner.preeval import common_period

        return int(min(common_period(info.inputs_read), MAX_PERIOD_SAMPLES))
    if dominant_hz:
        return int(min(max(round(SAMPLE_RATE_HZ / dominant_hz), 2), MAX_PERIOD_SAMPLES))
    return 40


def _signature(generator: CommandGenerator, info: LawInfo, trace: Trace) -> str:
    """Identity of the actuation: a hash of the law's commands regenerated on one common trace."""
    start = comparison_start(trace.n_samples)
    lines = generator.lines(info.law, trace.cp, trace.k0)[start:, : driven_lines(info.law.n_outputs)]
    return hashlib.blake2b(np.ascontiguousarray(lines).tobytes(), digest_size=12).hexdigest()


def best_laws(data: CampaignData, generator: CommandGenerator, top: int = TOP_ACTUATIONS) -> list[BestLaw]:
    """The top distinct actuations of the last generation (laws with identical commands grouped)."""
    if not data.generations:
        return []
    ranked = [m for m in data.generation(data.generations[-1]) if m.evaluated]
    if not ranked:
        return []
    common = _law_trace(data, ranked[0].law_hash)
    if common is None:
        baseline = data.baseline_trace_idx(data.generations[-1])
        common = None if baseline is None else data.trace(baseline, "short")
    groups: list[tuple[Individual, list[str], str | None]] = []
    seen_hashes: set[str] = set()
    for member in ranked:
        if member.law_hash in seen_hashes:
            continue
        seen_hashes.add(member.law_hash)
        info = data.laws[member.law_hash]
        signature = None if common is None else _signature(generator, info, common)
        match = next((g for g in groups if signature is not None and g[2] == signature), None)
        if match is None:
            match = next((g for g in groups if g[0].merge_key == member.merge_key), None)
        if match is not None:
            match[1].append(member.law_hash)
            continue
        if len(groups) < top:
            groups.append((member, [], signature))
    found = []
    for place, (member, equivalents, _) in enumerate(groups):
        info = data.laws[member.law_hash]
        trace = _law_trace(data, member.law_hash)
        source = "recorded"
        if trace is not None and trace.lines is not None:
            lines = trace.lines
            source = f"recorded ({trace.kind} trace of evaluation {trace.eval_idx})"
        elif common is not None:
            lines = generator.lines(info.law, common.cp, common.k0)[comparison_start(common.n_samples) :]
            source = f"regenerated on the sensor trace of evaluation {common.eval_idx}"
        else:
            continue
        u = command_signal(lines, info.law.n_outputs)
        f, s = psd(u)
        dominant = dominant_frequency(f, s)
        period = min(_period(info, dominant), u.size)
        first = period_start(u, period, comparison_start(u.size))
        driven = lines[first : first + period, : driven_lines(info.law.n_outputs)].astype(np.float64)
        found.append(
            BestLaw(
                label=f"b{place + 1}",
                law_hash=member.law_hash,
                expression=law_expression(info),
                equivalents=[law_expression(data.laws[h]) for h in equivalents[:MAX_EQUIVALENTS_SHOWN]],
                n_equivalents=len(equivalents),
                rank=member.rank,
                cost=member.cost,
                cost_std=member.cost_std,
                n_evaluations=member.n_evaluations,
                harmonic_only=info.reads_only_harmonics,
                command=u,
                command_source=source,
                frequency_hz=f,
                spectrum=s,
                dominant_hz=dominant,
                duty=duty_cycle(u),
                period_samples=period,
                period_lines=driven,
                energetics=_mean_energetics(data, member.law_hash),
            )
        )
    return found


def reference(data: CampaignData, sweep: list[SweepCase] | None) -> Reference | None:
    """b*: the best case of the sweep when one is given, else the best periodic-forcing law of the store."""
    return _sweep_reference(data, sweep) if sweep else _store_reference(data)


def _sweep_reference(data: CampaignData, sweep: list[SweepCase]) -> Reference:
    """The sweep's best case; its drag change needs the unforced C_D the store's evaluations report."""
    cd_unforced = next(
        (
            float(e.result.diagnostics["drag_coefficient_unforced"])
            for e in data.evaluations
            if "drag_coefficient_unforced" in e.result.diagnostics
        ),
        None,
    )
    case = best_case(sweep)
    command = case.pattern(max(SAMPLE_RATE_HZ, 20 * case.period))
    energy: dict[str, float] = {"j": case.j_mean, "c_mu": case.c_mu_mean}
    if case.drag_coefficient is not None:
        energy["drag_coefficient"] = case.drag_coefficient
        if cd_unforced is not None:
            energy["drag_coefficient_unforced"] = cd_unforced
            energy["delta_drag_coefficient"] = cd_unforced - case.drag_coefficient
    if case.actuation_efficiency is not None:
        energy["actuation_efficiency"] = case.actuation_efficiency
    if case.power_saving is not None:
        energy["power_saving"] = case.power_saving
    f, s = psd(command)
    return Reference(f"b* ({case.label})", case.j_mean, "sweep CSV", command, energy, f, s)


def _store_reference(data: CampaignData) -> Reference | None:
    """The periodic-forcing law (operator 'periodic') of lowest mean J among this campaign's evaluations."""
    periodic = {ind.law_hash for ind in data.individuals if ind.operator == "periodic"}
    best: tuple[float, str] | None = None
    for law_hash in sorted(periodic):
        js = [e.j for e in data.evaluations_of(law_hash) if e.j is not None]
        if js and (best is None or float(np.mean(js)) < best[0]):
            best = (float(np.mean(js)), law_hash)
    if best is None:
        return None
    info = data.laws[best[1]]
    energy = _mean_energetics(data, best[1])
    source = "periodic-forcing laws of this campaign"
    trace = _law_trace(data, best[1])
    if trace is None or trace.lines is None:
        return Reference(f"b* ({law_expression(info)})", best[0], source, None, energy)
    command = command_signal(trace.lines, info.law.n_outputs)
    f, s = psd(command)
    dominant = dominant_frequency(f, s)
    label = f"b* ({law_expression(info)})"
    if dominant is not None:
        label = f"b* (periodic St_H {strouhal(dominant):.2f}, DC {100 * duty_cycle(command):.0f} %)"
    return Reference(label, best[0], source, command, energy, f, s)


# ----- inputs ------------------------------------------------------------------------------


@dataclass(frozen=True)
class InputUsage:
    """Input shares per generation and the J of individuals by input."""

    inputs: list[str]
    shares: dict[int, dict[str, float]]
    costs: dict[int, dict[str, list[float]]]


def input_usage(data: CampaignData) -> InputUsage:
    """Shares over every individual of a generation; costs over its evaluated individuals."""
    population = {g: [data.laws[m.law_hash].law for m in data.generation(g)] for g in data.generations}
    evaluated = {
        g: [(data.laws[m.law_hash].law, m.cost) for m in data.generation(g) if m.evaluated]
        for g in data.generations
    }
    inputs = data.inputs or sorted({n for info in data.laws.values() for n in info.inputs_read})
    return InputUsage(inputs, input_shares(population, inputs), costs_by_input(evaluated, inputs))


# ----- the map -----------------------------------------------------------------------------


@dataclass(frozen=True)
class LawMap:
    """CMDS coordinates of the evaluated individuals, their clusters and the scaling's parameters."""

    coordinates: NDArray[np.float64]
    costs: NDArray[np.float64]
    generations: NDArray[np.int64]
    percentile: NDArray[np.float64]
    clusters: Clusters
    alpha: float
    quality: float
    n_distinct_laws: int
    left_out: int
    best_point: int


def law_map(data: CampaignData, generator: CommandGenerator, max_laws: int = MAX_MAP_LAWS) -> LawMap | None:
    """The map of every evaluated individual whose law kept a short trace (None with fewer than 3)."""
    points: list[Individual] = []
    traces: dict[str, Trace] = {}
    left_out = 0
    for g in reversed(data.generations):
        for member in data.generation(g):
            if not member.evaluated:
                left_out += 1
                continue
            if member.law_hash not in traces:
                idx = data.first_trace_idx(member.law_hash, "short")
                kind = "short"
                if idx is None:
                    idx = data.first_trace_idx(member.law_hash, "full")
                    kind = "full"
                trace = None if idx is None or len(traces) >= max_laws else data.trace(idx, kind)
                if trace is None:
                    left_out += 1
                    continue
                traces[member.law_hash] = trace
            points.append(member)
    if len(points) < 3:
        return None
    points.reverse()
    hashes = list(dict.fromkeys(p.law_hash for p in points))
    row = {h: i for i, h in enumerate(hashes)}
    term = command_term(
        [data.laws[h].law for h in hashes],
        [traces[h] for h in hashes],
        [data.laws[h].reads_only_harmonics for h in hashes],
        generator,
    )
    index = np.array([row[p.law_hash] for p in points])
    command = term[np.ix_(index, index)]
    costs = np.array([p.cost for p in points])
    alpha = penalty_coefficient(command, costs)
    d2 = squared_distances(command, costs, alpha)
    scaling = classical_mds(np.sqrt(np.clip(d2, 0.0, None)), 2)
    clusters = cluster(scaling.coordinates, costs, DEFAULT_CLUSTERS)
    return LawMap(
        coordinates=scaling.coordinates,
        costs=costs,
        generations=np.array([p.generation for p in points]),
        percentile=percentile_rank(costs),
        clusters=clusters,
        alpha=alpha,
        quality=scaling.quality,
        n_distinct_laws=len(hashes),
        left_out=left_out,
        best_point=int(np.argmin(costs)),
    )


# ----- sensors -----------------------------------------------------------------------------


@dataclass(frozen=True)
class SensorResponse:
    """Spectra of s1..s4 unforced and with the best law, and their coherence with its command."""

    label: str
    baseline_idx: int
    forced_idx: int
    forced_kind: str
    frequency_hz: NDArray[np.float64]
    unforced: list[NDArray[np.float64]]
    unforced_frequency_hz: NDArray[np.float64]
    forced: list[NDArray[np.float64]]
    coherence_frequency_hz: NDArray[np.float64]
    coherence: list[NDArray[np.float64]]
    dominant_hz: float | None
    sensors: tuple[int, ...] = SYMMETRY_SENSORS


def sensor_segment(n_samples: int) -> int:
    """Welch segment for sensor spectra: a quarter of the trace (at least 256 samples, at most 2000)."""
    return int(min(n_samples, 2000, max(256, n_samples // 4)))


def sensor_response(
    data: CampaignData, best: BestLaw | None, generator: CommandGenerator
) -> SensorResponse | None:
    """None when the best law or an unforced trace is missing."""
    from learner.report.spectra import coherence_amplitude

    if best is None:
        return None
    trace = _law_trace(data, best.law_hash)
    if trace is None:
        return None
    evaluation = data.evaluation(trace.eval_idx)
    baseline_idx = data.baseline_trace_idx(None if evaluation is None else evaluation.generation)
    baseline = None if baseline_idx is None else data.trace(baseline_idx, "short")
    if baseline is None:
        return None
    info = data.laws[best.law_hash]
    lines = trace.lines if trace.lines is not None else generator.lines(info.law, trace.cp, trace.k0)
    u = command_signal(lines, info.law.n_outputs)
    unforced, forced, coherent = [], [], []
    f_u = f_f = f_c = np.zeros(0)
    for sensor in SYMMETRY_SENSORS:
        if sensor >= N_SENSORS:
            continue
        f_u, s_u = psd(baseline.cp[:, sensor], segment=sensor_segment(baseline.n_samples))
        f_f, s_f = psd(trace.cp[:, sensor], segment=sensor_segment(trace.n_samples))
        f_c, c = coherence_amplitude(u, trace.cp[:, sensor])
        unforced.append(s_u)
        forced.append(s_f)
        coherent.append(c)
    return SensorResponse(
        label=best.label,
        baseline_idx=baseline.eval_idx,
        forced_idx=trace.eval_idx,
        forced_kind=trace.kind,
        frequency_hz=f_f,
        unforced=unforced,
        unforced_frequency_hz=f_u,
        forced=forced,
        coherence_frequency_hz=f_c,
        coherence=coherent,
        dominant_hz=best.dominant_hz,
    )
