"""The LGPC campaign: generations of laws evaluated, ranked and bred, with the paper's refinements.

The campaign is a deterministic function of (config, seed, recorded evaluations): every
random choice comes from one generator seeded with the campaign seed, every evaluation
seed from (campaign seed, evaluation index). Restarting on an existing store replays the
recorded evaluations and carries on where the store ends.
"""

from __future__ import annotations

import json
import math
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from learner.breeding import Offspring as Child
from learner.breeding import Ranked, breed, mutant
from learner.config import CampaignConfig
from learner.errors import ConfigError, EvaluatorError, ReplayDivergenceError, StoreError
from learner.evaluators.base import BaselineRef, Evaluator, KeepsResults, Timeline
from learner.ledger import Ledger, Outcome, Request
from learner.lgp import LawShape, campaign_constants, random_law
from learner.objective import cost, energy_terms
from learner.preeval import (
    CommandRunner,
    actuation_key,
    harmonic_commands,
    reads_only_harmonics,
    verdict_of,
)
from learner.seeding import build_seeds, seed_sources
from learner.stopping import StopDecision, should_stop
from learner.store import CampaignStore, IndividualRow, LawRow, RankingRow
from protocol.constants import N_SENSORS, SAMPLE_RATE_HZ
from protocol.law import LawSpec
from protocol.results import EvaluationResult
from rt_loop.law.compile import CompiledLaw, compile_law

Offspring = tuple[LawSpec, str, tuple[tuple[int, int], ...], str | None]
"""A law to place in the next generation: (law, operator, parents, origin)."""

STATUS_EVALUATED = "evaluated"
STATUS_CONSTANT = "penalized_constant"
STATUS_INVALID = "penalized_invalid"


@dataclass
class Individual:
    """One member of a generation, with what the campaign derived from its law."""

    position: int
    law: LawSpec
    operator: str
    parents: tuple[tuple[int, int], ...]
    origin: str | None
    compiled: CompiledLaw
    law_hash: str
    merge_key: str
    harmonic_only: bool
    actuation: str | None
    preeval: str


@dataclass(frozen=True)
class Standing:
    """A merge key's cost in one generation."""

    cost: float
    n_evaluations: int
    std: float | None
    status: str


@dataclass
class GenerationReport:
    """What one generation did, for progress, logs and the benchmark."""

    generation: int
    best_cost: float
    best_hash: str
    best_position: int
    evaluations: int
    penalized: int
    distinct: int
    wall_s: float
    overhead_s: float
    replayed: int
    diversity: Diversity | None = None


@dataclass(frozen=True)
class Diversity:
    """Effective size of one generation: how many individuals differ in what they command."""

    individuals: int
    distinct_laws: int
    """Distinct law hashes (effective programs)."""
    distinct_commands: int
    """Distinct command sequences after the settle time among the non-constant individuals
    (open-loop laws from k = 0, feedback laws on the campaign's first unforced trace)."""
    constant: int
    redrawn: int = 0
    """Laws drawn again because they were constant or repeated commands: generation 1's random
    laws (``redraw_tries``), later generations' children (``distinct_offspring``)."""

    def as_dict(self) -> dict[str, int]:
        """The counts, for the store's meta table and logs."""
        return {
            "individuals": self.individuals,
            "distinct_laws": self.distinct_laws,
            "distinct_commands": self.distinct_commands,
            "constant": self.constant,
            "redrawn": self.redrawn,
        }


@dataclass
class CampaignResult:
    """The campaign's outcome: the final ranking's best laws and why it stopped."""

    generations: int
    stop_reason: str
    best_cost: float
    best_hash: str
    best_law: LawSpec
    evaluations: int
    reports: list[GenerationReport] = field(default_factory=list)


@dataclass
class _Memo:
    """Per-law facts computed once per campaign (pre-evaluation depends on the trace too)."""

    compiled: CompiledLaw
    harmonic_only: bool
    actuation: str | None
    harmonic_verdict: str | None
    commands_key: str | None
    """Identity of the commands after settling (see Diversity); None without pre-evaluation data."""


class Campaign:
    """Runs (or resumes) one campaign on a store through one evaluator."""

    def __init__(
        self,
        config: CampaignConfig,
        seed: int,
        store: CampaignStore,
        evaluator: Evaluator,
        *,
        command: str = "",
        on_outcome: Callable[[Outcome], None] | None = None,
        on_generation: Callable[[GenerationReport], None] | None = None,
        on_generation_start: Callable[[int, int], None] | None = None,
        render_expressions: bool = True,
    ) -> None:
        self.config = config
        self.seed = int(seed)
        self.store = store
        self.evaluator = evaluator
        self.command = command
        self.on_generation = on_generation
        self.on_generation_start = on_generation_start
        self.render_expressions = render_expressions
        self.ledger = Ledger(store, evaluator, self.seed, on_outcome)
        self.runner = CommandRunner()
        self.rng = np.random.default_rng(self.seed)
        self.timeline = Timeline(
            settle_s=config.timeline.settle_s,
            window_s=config.timeline.window_s,
            rest_s=config.timeline.rest_s,
            baseline_window_s=config.timeline.baseline_window_s,
        )
        self._memo: dict[str, _Memo] = {}
        self._preeval_memo: dict[tuple[str, int], str] = {}
        self._history: dict[str, list[tuple[int, float]]] = {}
        self._baseline: BaselineRef | None = None
        self._baseline_idx: int | None = None
        self._trace: np.ndarray | None = None
        self._trace_idx: int | None = None
        self._first_trace: np.ndarray | None = None
        self._settle_samples = round(config.timeline.settle_s * SAMPLE_RATE_HZ)
        self._judged_from = 0
        self._first_judged_from = 0
        self._redrawn = 0
        self._redraw_s = 0.0
        self._rebred = 0
        self.reports: list[GenerationReport] = []
        self.overhead_s = 0.0

    # ----- set-up ------------------------------------------------------------------------

    def _identity(self) -> dict[str, str]:
        return {
            "campaign_seed": str(self.seed),
            "config_json": self.config.to_json(),
            "config_fingerprint": self.config.fingerprint(),
            "preset": self.config.preset or "",
            "campaign_id": uuid.uuid4().hex,
        }

    def _open(self) -> None:
        """Write the campaign's identity, or check that this command matches the stored one."""
        if self.store.initialise(self._identity()):
            return
        meta = self.store.meta()
        same = meta.get("campaign_seed") == str(self.seed) and meta.get("config_fingerprint") == (
            self.config.fingerprint()
        )
        if not same and self.store.is_blank():
            # A start that failed before any generation or evaluation (bad seeding, no loop up):
            # nothing is recorded, so the corrected command may give the store a new identity.
            self.store.replace_identity(self._identity())
            return
        if meta.get("campaign_seed") != str(self.seed):
            raise StoreError(
                f"store {str(self.store.path)!r} holds campaign seed {meta.get('campaign_seed')}; "
                "this command "
                f"gives seed {self.seed}. Resume with --seed {meta.get('campaign_seed')} or use a new --store"
            )
        if meta.get("config_fingerprint") != self.config.fingerprint():
            stored = json.loads(meta.get("config_json", "{}"))
            differences = _differences(stored, json.loads(self.config.to_json()))
            raise StoreError(
                f"store {str(self.store.path)!r} was made with another configuration ("
                + "; ".join(differences[:8])
                + "). Only [stopping] may change on resume; use the stored configuration or a new --store"
            )
        if meta.get("config_json") != self.config.to_json():
            self.store.set_meta("config_json", self.config.to_json())

    def _shape(self, literals: list[float]) -> LawShape:
        laws = self.config.laws
        constants = campaign_constants(
            self.rng, laws.n_constants, laws.constant_low, laws.constant_high, literals
        )
        return LawShape(
            inputs=tuple(laws.inputs),
            constants=tuple(constants),
            n_outputs=laws.n_outputs,
            operators=tuple(laws.operators),
            min_instructions=laws.min_instructions,
            max_instructions=laws.max_instructions,
        )

    # ----- the campaign ------------------------------------------------------------------

    def run(self) -> CampaignResult:
        """Run generations until a stopping criterion holds; return the final best law."""
        self._open()
        campaign_id = self.store.meta()["campaign_id"]
        self.evaluator.bind(campaign_id, self.config.laws.inputs, self.config.laws.max_instructions)
        self.store.begin_run(self.command, self.evaluator.description)
        sources = seed_sources(self.config)
        literals = [value for source in sources for value in source.literals]
        self.shape = self._shape(literals)
        self.store.set_meta("constant_table", json.dumps(list(self.shape.constants)))
        seeds = build_seeds(self.rng, sources, self.shape)
        population_size = self.config.evolution.population
        if len(seeds) > population_size:
            raise ConfigError(
                f"{len(seeds)} seed laws do not fit a population of {population_size}; "
                "raise evolution.population or seed fewer laws"
            )
        offspring: list[Offspring] = [(seed.law, seed.operator, (), seed.origin) for seed in seeds]
        offspring += [
            (random_law(self.rng, self.shape), "random", (), None)
            for _ in range(population_size - len(seeds))
        ]
        generation = 1
        stop: StopDecision | None = None
        try:
            self._measure_baseline(generation=0)
            redraw_started = time.perf_counter()
            offspring = self._redraw_first_generation(offspring)
            self._redraw_s = time.perf_counter() - redraw_started
            while True:
                started = time.perf_counter()
                waited = self.ledger.stats.wait_s
                replayed = self.ledger.stats.replayed
                if generation > 1 and self.config.timeline.baseline_every_generation:
                    self._measure_baseline(generation)
                individuals = self._start_generation(generation, offspring)
                self.store.set_generation_baseline(generation, self._baseline_idx or 0)
                ranking, standings = self._evaluate_generation(generation, individuals)
                n_evaluations = self.ledger.next_index
                rows = self._ranking_rows(ranking, standings)
                self.store.record_ranking(generation, rows, n_evaluations)
                best = ranking[0]
                report = GenerationReport(
                    generation,
                    rows[0].cost,
                    best.law_hash,
                    best.position,
                    n_evaluations,
                    sum(1 for r in rows if r.status != STATUS_EVALUATED),
                    len(standings),
                    0.0,
                    0.0,
                    self.ledger.stats.replayed - replayed,
                    self._diversity(generation, individuals),
                )
                self.reports.append(report)
                rendering = 0.0
                if self.render_expressions:
                    before = time.perf_counter()
                    self._render([ind.law_hash for ind in ranking[:5]])
                    rendering = time.perf_counter() - before
                stop = should_stop(
                    self.config.stopping,
                    generation,
                    [r.best_cost for r in self.reports],
                    n_evaluations,
                    self._evaluations_per_generation(),
                    self.store.elapsed_s(),
                    next_generation_recorded=self.store.generation_row(generation + 1) is not None,
                )
                if stop.stop:
                    self.store.record_stop(generation, stop.reason)
                    self._finish_report(report, started, waited, rendering)
                    break
                ranked = [Ranked(i + 1, ind.position, generation, ind.law) for i, ind in enumerate(ranking)]
                children = self._distinct_children(
                    breed(self.rng, ranked, self.shape, self.config.evolution), ranked
                )
                offspring = [(c.law, c.operator, c.parents, None) for c in children]
                self._finish_report(report, started, waited, rendering)
                generation += 1
        finally:
            self.store.touch_run("stopped" if stop is not None and stop.stop else "interrupted")
        if isinstance(self.evaluator, KeepsResults):
            self.evaluator.finish()
        if self.render_expressions:
            self._render(None)
        return CampaignResult(
            generations=generation,
            stop_reason=stop.reason,
            best_cost=self.reports[-1].best_cost,
            best_hash=self.reports[-1].best_hash,
            best_law=ranking[0].law,
            evaluations=self.ledger.next_index,
            reports=self.reports,
        )

    def _finish_report(
        self, report: GenerationReport, started: float, waited: float, rendering: float
    ) -> None:
        """Wall time of the generation (generation 1's re-draws included); overhead = that minus waiting
        on the evaluator and rendering."""
        report.wall_s = time.perf_counter() - started + (self._redraw_s if report.generation == 1 else 0.0)
        report.overhead_s = report.wall_s - (self.ledger.stats.wait_s - waited) - rendering
        if self.on_generation is not None:
            self.on_generation(report)

    def _evaluations_per_generation(self) -> int:
        if len(self.reports) < 2:
            return self.reports[-1].evaluations if self.reports else 0
        return self.reports[-1].evaluations - self.reports[-2].evaluations

    # ----- baselines and pre-evaluation ---------------------------------------------------

    def _measure_baseline(self, generation: int) -> None:
        """The unforced reference (and, for pre-evaluation, its short trace); invalid ones re-run.

        The trace covers the settle time plus ``pre_evaluation_s`` (constancy is judged after
        the settle time), within the baseline window a loop can record.
        """
        refinements = self.config.refinements
        timeline = self.config.timeline
        pre_s = 0.0
        if refinements.pre_evaluation:
            settled = min(timeline.settle_s + refinements.pre_evaluation_s, timeline.baseline_window_s)
            pre_s = max(refinements.pre_evaluation_s, settled)
        trace_s = max(self.config.traces.short_s, pre_s)
        samples = round(trace_s * SAMPLE_RATE_HZ)
        reasons: list[str] = []
        fresh_failures = 0
        attempt = 0
        while True:
            request = self.ledger.request(
                "baseline",
                "baseline" if attempt == 0 else "baseline_rerun",
                generation,
                self.timeline,
                short_trace_samples=samples,
                plant_overrides=self.config.plant.overrides,
                trace_compression=self.config.traces.compression_level,
            )
            attempt += 1
            outcome = self.ledger.run([request], want_trace=True)[request.task.index]
            if outcome.valid:
                break
            # Invalid baselines replayed from an earlier run do not count: the rig stopped that run,
            # so a resume measures again (up to max_reruns + 1 times) instead of replaying the stop.
            fresh_failures += not outcome.replayed
            reasons.append(f"evaluation {outcome.index}")
            if fresh_failures > refinements.max_reruns:
                raise EvaluatorError(
                    f"the baseline before generation {max(generation, 1)} was invalid {fresh_failures} times "
                    f"in this run ({', '.join(reasons[-fresh_failures:])}); check the rig (the store keeps "
                    "each result's reasons) and resume: the resume measures the baseline again"
                )
        self._check_energy(outcome)
        self._baseline = BaselineRef(mean_cp=outcome.mean_cp, baseline_id=f"eval-{outcome.index}")
        self._baseline_idx = outcome.index
        if refinements.pre_evaluation:
            self._set_trace(outcome)

    def _set_trace(self, outcome: Outcome) -> None:
        trace = outcome.trace
        if trace is None:
            raise StoreError(
                f"baseline evaluation {outcome.index} came without its unforced trace; "
                "pre-evaluation needs it "
                "(turn refinements.pre_evaluation off, or use an evaluator that records baseline traces)"
            )
        wanted = self._settle_samples + round(self.config.refinements.pre_evaluation_s * SAMPLE_RATE_HZ)
        n = min(trace.n_samples, wanted)
        cp = np.ascontiguousarray(trace.cp_array()[:n, :N_SENSORS], dtype=np.float64)
        self._trace = cp
        self._trace_idx = outcome.index
        self._judged_from = self._settle_samples if n > self._settle_samples else 0
        if self._first_trace is None:
            self._first_trace = cp
            self._first_judged_from = self._judged_from

    def _facts(self, law: LawSpec) -> tuple[str, _Memo]:
        compiled = compile_law(law)
        law_hash = compiled.law_hash
        memo = self._memo.get(law_hash)
        if memo is None:
            harmonic_only = reads_only_harmonics(compiled.inputs_read)
            actuation = None
            verdict = None
            commands = None
            settle = self._settle_samples
            if harmonic_only:
                u = harmonic_commands(self.runner, compiled, settle)
                verdict = verdict_of(u, compiled.n_outputs, settle).verdict
                commands = actuation_key(u, compiled.n_outputs, settle)
                if self.config.refinements.harmonic_equivalence != "off":
                    actuation = commands
            elif self._first_trace is not None:
                u = self.runner.commands(compiled, self._first_trace)
                commands = actuation_key(u, compiled.n_outputs, self._first_judged_from, prefix="cmd")
                if self._trace is self._first_trace:
                    verdict_now = verdict_of(u, compiled.n_outputs, self._judged_from).verdict
                    self._preeval_memo[(law_hash, self._trace_idx or 0)] = verdict_now
            memo = _Memo(compiled, harmonic_only, actuation, verdict, commands)
            self._memo[law_hash] = memo
        return law_hash, memo

    def _preevaluate(self, law_hash: str, memo: _Memo) -> str:
        if not self.config.refinements.pre_evaluation:
            return "skipped"
        if memo.harmonic_verdict is not None:
            return memo.harmonic_verdict
        key = (law_hash, self._trace_idx or 0)
        verdict = self._preeval_memo.get(key)
        if verdict is None:
            assert self._trace is not None
            verdict = verdict_of(
                self.runner.commands(memo.compiled, self._trace), memo.compiled.n_outputs, self._judged_from
            ).verdict
            self._preeval_memo[key] = verdict
        return verdict

    def _merge_key(self, law_hash: str, memo: _Memo) -> str:
        """Whose evaluations a law shares: its own, or its actuation's (harmonic/feedback ``merge``)."""
        refinements = self.config.refinements
        if memo.actuation is not None and refinements.harmonic_equivalence == "merge":
            return memo.actuation
        if (
            not memo.harmonic_only
            and memo.commands_key is not None
            and refinements.feedback_equivalence == "merge"
        ):
            return memo.commands_key
        return law_hash

    def _redraw_first_generation(self, offspring: list[Offspring]) -> list[Offspring]:
        """Random laws of generation 1 drawn again (bounded) while constant or repeating commands.

        Seeds are kept as given. A law is accepted when the pre-evaluation finds it varying
        after the settle time and no earlier individual gives the same commands; after
        ``refinements.redraw_tries`` draws the last one stays (and is penalised if constant).
        """
        tries = self.config.refinements.redraw_tries
        if not self.config.refinements.pre_evaluation or tries == 0:
            return offspring
        seen: set[str] = set()
        result: list[Offspring] = []
        for law, operator, parents, origin in offspring:
            for attempt in range(tries + 1):
                law_hash, memo = self._facts(law)
                fresh = memo.commands_key is None or memo.commands_key not in seen
                varying = self._preevaluate(law_hash, memo) == "varying"
                if operator != "random" or (fresh and varying) or attempt == tries:
                    break
                law = random_law(self.rng, self.shape)
                self._redrawn += 1
            if memo.commands_key is not None:
                seen.add(memo.commands_key)
            result.append((law, operator, parents, origin))
        return result

    def _distinct_children(self, children: list[Child], ranked: list[Ranked]) -> list[Child]:
        """With ``distinct_offspring``: crossover and mutation children that are constant (on the latest
        unforced trace) or repeat an earlier child's commands are replaced by new mutations, bounded
        by ``redraw_tries``; elitism and replication copies are kept as the paper breeds them.
        """
        refinements = self.config.refinements
        if not refinements.distinct_offspring or not refinements.pre_evaluation:
            return children
        seen: set[str] = set()
        result: list[Child] = []
        self._rebred = 0
        for child in children:
            for attempt in range(refinements.redraw_tries + 1):
                law_hash, memo = self._facts(child.law)
                if child.operator not in ("crossover", "mutation") or attempt == refinements.redraw_tries:
                    break
                if memo.commands_key not in seen and self._preevaluate(law_hash, memo) == "varying":
                    break
                child = mutant(self.rng, ranked, self.shape, self.config.evolution)
                self._rebred += 1
            if memo.commands_key is not None:
                seen.add(memo.commands_key)
            result.append(child)
        return result

    def _diversity(self, generation: int, individuals: list[Individual]) -> Diversity:
        """Count and record (store meta ``diversity``) the generation's effective size."""
        keys = {
            self._memo[ind.law_hash].commands_key or ind.law_hash
            for ind in individuals
            if ind.preeval not in ("constant_off", "constant_on")
        }
        diversity = Diversity(
            individuals=len(individuals),
            distinct_laws=len({ind.law_hash for ind in individuals}),
            distinct_commands=len(keys),
            constant=sum(1 for ind in individuals if ind.preeval in ("constant_off", "constant_on")),
            redrawn=self._redrawn if generation == 1 else self._rebred,
        )
        stored = json.loads(self.store.meta().get("diversity", "{}"))
        stored[str(generation)] = diversity.as_dict()
        self.store.set_meta("diversity", json.dumps(stored, sort_keys=True))
        return diversity

    # ----- one generation ----------------------------------------------------------------

    def _start_generation(
        self,
        generation: int,
        offspring: list[Offspring],
    ) -> list[Individual]:
        state = json.dumps(self.rng.bit_generator.state, sort_keys=True)
        individuals: list[Individual] = []
        for position, (law, operator, parents, origin) in enumerate(offspring):
            law_hash, memo = self._facts(law)
            merge_key = self._merge_key(law_hash, memo)
            individuals.append(
                Individual(
                    position,
                    law,
                    operator,
                    parents,
                    origin,
                    memo.compiled,
                    law_hash,
                    merge_key,
                    memo.harmonic_only,
                    memo.actuation,
                    self._preevaluate(law_hash, memo),
                )
            )
        if self.on_generation_start is not None:
            self.on_generation_start(generation, len(individuals))
        stored = self.store.generation_row(generation)
        if stored is not None:
            hashes = self.store.individual_hashes(generation)
            if stored["rng_state"] != state or hashes != [ind.law_hash for ind in individuals]:
                raise ReplayDivergenceError(
                    f"generation {generation} in {str(self.store.path)!r} differs from what this run bred "
                    "(another lgpc version or configuration wrote it); resume with the same ones "
                    "or use a new --store"
                )
            return individuals
        laws: dict[str, LawRow] = {}
        for ind in individuals:
            if ind.law_hash not in laws:
                laws[ind.law_hash] = LawRow(
                    ind.law_hash,
                    ind.law.effective().model_dump_json(),
                    ind.compiled.n_effective,
                    list(ind.compiled.inputs_read),
                    ind.harmonic_only,
                    ind.actuation,
                    generation,
                )
        rows = [
            IndividualRow(
                generation,
                ind.position,
                ind.law_hash,
                ind.merge_key,
                ind.law.model_dump_json(),
                len(ind.law.instructions),
                ind.operator,
                [list(p) for p in ind.parents],  # type: ignore[misc]
                ind.origin,
                ind.preeval,
            )
            for ind in individuals
        ]
        self.store.start_generation(generation, state, laws.values(), rows)
        return individuals

    def _law_request(
        self, generation: int, ind: Individual, purpose: str, *, full_trace: bool = False
    ) -> Request:
        traces = self.config.traces
        keep_short = purpose != "reevaluation" or traces.short_for_reevaluations
        return self.ledger.request(
            "law",
            purpose,
            generation,
            self.timeline,
            law=ind.law.effective(),
            law_hash=ind.law_hash,
            merge_key=ind.merge_key,
            baseline=self._baseline,
            baseline_idx=self._baseline_idx,
            short_trace_samples=round(traces.short_s * SAMPLE_RATE_HZ) if keep_short else 0,
            full_trace=full_trace,
            trace_compression=traces.compression_level,
            plant_overrides=self.config.plant.overrides,
            n_outputs=self.config.laws.n_outputs,
        )

    def _run_with_reruns(self, generation: int, requests: list[tuple[Request, Individual]]) -> None:
        """Evaluate; re-run invalid results (bounded); record valid J values by merge key."""
        pending = requests
        for attempt in range(self.config.refinements.max_reruns + 1):
            if not pending:
                return
            outcomes = self.ledger.run([request for request, _ in pending])
            retry: list[tuple[Request, Individual]] = []
            for request, ind in pending:
                outcome = outcomes[request.task.index]
                if outcome.valid and outcome.j is not None and math.isfinite(outcome.j):
                    self._history.setdefault(ind.merge_key, []).append((generation, self._cost(outcome)))
                elif attempt < self.config.refinements.max_reruns:
                    retry.append((self._law_request(generation, ind, "rerun"), ind))
            pending = retry

    def _result(self, outcome: Outcome) -> EvaluationResult:
        """The whole result of an outcome: fresh from the evaluator, or as the store holds it."""
        if outcome.result is not None:
            return outcome.result
        return self.ledger.recorded[outcome.index].result()

    def _cost(self, outcome: Outcome) -> float:
        """The objective's ranking cost of one valid evaluation (J itself by default)."""
        assert outcome.j is not None
        if self.config.objective == "J":
            return outcome.j
        energy = self.config.energy
        terms = energy_terms(self._result(outcome), energy, self.config.plant.overrides)
        return cost(self.config.objective, outcome.j, terms, energy.gamma)

    def _check_energy(self, outcome: Outcome) -> None:
        """Before any law runs: an energy-aware objective needs C_mu from the baseline's source."""
        if self.config.objective == "J":
            return
        if energy_terms(self._result(outcome), self.config.energy, self.config.plant.overrides) is None:
            raise ConfigError(
                f"objective {self.config.objective!r} needs C_mu, but the baseline (evaluation "
                f"{outcome.index}) carries no plant energetics (a rig): set energy.jet_velocity_m_s to the "
                'jet-velocity calibration (docs/campaign.md), or use objective = "J"'
            )

    def _standing(self, generation: int, ind: Individual) -> Standing:
        penalty = self.config.refinements.penalty_cost
        if ind.preeval in ("constant_off", "constant_on"):
            return Standing(penalty, 0, None, STATUS_CONSTANT)
        values = self._history.get(ind.merge_key, [])
        if not self.config.refinements.average_all_evaluations:
            current = [j for g, j in values if g == generation]
            values = [(generation, j) for j in current] if current else values
        if not values:
            return Standing(penalty, 0, None, STATUS_INVALID)
        js = np.array([j for _, j in values], dtype=np.float64)
        std = float(js.std(ddof=1)) if js.size > 1 else None
        return Standing(float(js.mean()), int(js.size), std, STATUS_EVALUATED)

    def _rank(
        self, generation: int, individuals: list[Individual]
    ) -> tuple[list[Individual], dict[str, Standing]]:
        standings = {ind.merge_key: self._standing(generation, ind) for ind in individuals}
        ranking = sorted(individuals, key=lambda ind: (standings[ind.merge_key].cost, ind.position))
        return ranking, standings

    def _evaluate_generation(
        self, generation: int, individuals: list[Individual]
    ) -> tuple[list[Individual], dict[str, Standing]]:
        refinements = self.config.refinements
        first: list[tuple[Request, Individual]] = []
        seen: set[str] = set()
        for ind in individuals:
            if ind.preeval in ("constant_off", "constant_on") or ind.merge_key in seen:
                continue
            seen.add(ind.merge_key)
            if not refinements.reevaluate_repeats and self._history.get(ind.merge_key):
                continue
            first.append((self._law_request(generation, ind, "first"), ind))
        self._run_with_reruns(generation, first)
        ranking, standings = self._rank(generation, individuals)
        top: list[Individual] = []
        for ind in ranking:
            if len(top) == refinements.reevaluate_top:
                break
            if standings[ind.merge_key].status == STATUS_EVALUATED and all(
                t.merge_key != ind.merge_key for t in top
            ):
                top.append(ind)
        repeats: list[tuple[Request, Individual]] = []
        for place, ind in enumerate(top):
            for repeat in range(refinements.reevaluations):
                full = repeat == 0 and place < self.config.traces.full_top
                repeats.append((self._law_request(generation, ind, "reevaluation", full_trace=full), ind))
        self._run_with_reruns(generation, repeats)
        return self._rank(generation, individuals)

    def _ranking_rows(self, ranking: list[Individual], standings: dict[str, Standing]) -> list[RankingRow]:
        return [
            RankingRow(
                rank + 1,
                ind.position,
                ind.law_hash,
                ind.merge_key,
                standings[ind.merge_key].cost,
                standings[ind.merge_key].n_evaluations,
                standings[ind.merge_key].std,
                standings[ind.merge_key].status,
            )
            for rank, ind in enumerate(ranking)
        ]

    # ----- expressions (lazily, outside the evaluation path) -------------------------------

    def _render(self, hashes: list[str] | None) -> None:
        render_pending_expressions(self.store, hashes)


def render_pending_expressions(store: CampaignStore, hashes: list[str] | None = None) -> int:
    """Render exact and simplified expressions of laws that lack them (all, or the given hashes)."""
    rendered = pending_expressions(store, hashes)
    if rendered:
        store.set_expressions([(law_hash, *expressions) for law_hash, expressions in rendered.items()])
    return len(rendered)


def pending_expressions(store: CampaignStore, hashes: list[str] | None = None) -> dict[str, tuple[str, str]]:
    """(exact, simplified) of laws whose expressions the store lacks, rendered without writing them.

    Simplification runs in a worker bounded per law (learner.lgp.rendering); a law past the
    budget keeps its exact form with rounded constants, and a warning says how many.
    """
    from learner.lgp import exact_expression
    from learner.lgp.rendering import BoundedRenderer
    from learner.logs import get_logger

    log = get_logger("lgpc.render")
    pending = store.laws_without_expressions()
    if hashes is not None:
        wanted = set(hashes)
        pending = [(h, text) for h, text in pending if h in wanted]
    rendered: dict[str, tuple[str, str]] = {}
    if not pending:
        return rendered
    unsimplified: list[str] = []
    with BoundedRenderer() as renderer:
        for law_hash, text in pending:
            law = LawSpec.model_validate_json(text)
            shown = renderer.simplified(law)
            if not shown.simplified:
                unsimplified.append(law_hash)
                log.warning("expression_not_simplified", law=law_hash[:12], reason=shown.reason)
            rendered[law_hash] = (exact_expression(law), shown.text)
        budget = renderer.budget_s
    if unsimplified:
        log.warning(
            "expressions_not_simplified",
            n=len(unsimplified),
            budget_s=budget,
            hint="shown in exact form; raise lgpc --render-budget-s to simplify them",
        )
    return rendered


def _differences(stored: dict[str, object], current: dict[str, object], prefix: str = "") -> list[str]:
    """``key: stored -> current`` for every differing leaf (stopping excluded)."""
    found: list[str] = []
    for key in sorted(set(stored) | set(current)):
        if not prefix and key in ("stopping", "description"):
            continue
        a, b = stored.get(key), current.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            found += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            found.append(f"{prefix}{key}: {a!r} -> {b!r}")
    return found
