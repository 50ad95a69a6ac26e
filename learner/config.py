"""The campaign configuration: one validated TOML file, the paper's values as defaults.

Every section forbids unknown keys and is frozen, so a typo such as ``populaton`` is an
error naming the key, never a silently ignored setting.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from learner.errors import ConfigError
from learner.validation import format_validation_error
from protocol.law import OPERATOR_NAMES, check_input_names, check_operator_names

Probability = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LawsConfig(_Section):
    """What a law reads and drives, and the bounds of its program (paper table 1)."""

    inputs: list[str] = Field(min_length=1, max_length=256, description="input names, e.g. h1 or s'4")
    n_outputs: Literal[1, 4] = Field(1, description="1: all four edges in unison; 4: independent edges")
    operators: list[str] = Field(default_factory=lambda: list(OPERATOR_NAMES))
    min_instructions: int = Field(5, ge=1, le=1000)
    max_instructions: int = Field(30, ge=1, le=1000)
    n_constants: int = Field(6, ge=0, le=200, description="random constants of the campaign's table")
    constant_low: FiniteFloat = -1.0
    constant_high: FiniteFloat = 1.0

    @field_validator("inputs")
    @classmethod
    def _known_inputs(cls, value: list[str]) -> list[str]:
        check_input_names(value)
        if len(set(value)) != len(value):
            raise ValueError("inputs repeats a name; list each input once")
        return value

    @field_validator("operators")
    @classmethod
    def _known_operators(cls, value: list[str]) -> list[str]:
        check_operator_names(value)
        if len(set(value)) != len(value):
            raise ValueError("operators repeats a name; list each operator once")
        return value

    @model_validator(mode="after")
    def _bounds_ordered(self) -> LawsConfig:
        if self.min_instructions > self.max_instructions:
            raise ValueError(
                f"min_instructions ({self.min_instructions}) exceeds max_instructions "
                f"({self.max_instructions}); set min_instructions <= max_instructions"
            )
        if not self.constant_low < self.constant_high:
            raise ValueError(
                f"constant_low ({self.constant_low}) must be below constant_high ({self.constant_high})"
            )
        return self


class EvolutionConfig(_Section):
    """Population and genetic operators (paper table 1)."""

    population: int = Field(50, ge=2, le=100_000)
    tournament: int = Field(7, ge=1, le=100_000)
    elitism: int = Field(1, ge=0, le=100_000)
    replication: Probability = 0.1
    crossover: Probability = 0.5
    mutation: Probability = 0.4

    @model_validator(mode="after")
    def _consistent(self) -> EvolutionConfig:
        total = self.replication + self.crossover + self.mutation
        if abs(total - 1.0) > 1e-9:
            raise ValueError(
                f"replication + crossover + mutation = {total:g}; the three probabilities must sum to 1"
            )
        if self.tournament > self.population:
            raise ValueError(
                f"tournament ({self.tournament}) exceeds population ({self.population}); "
                "a tournament draws distinct individuals of one generation"
            )
        if self.elitism >= self.population:
            raise ValueError(
                f"elitism ({self.elitism}) must be below population ({self.population}) "
                "so that breeding fills at least one place"
            )
        return self


class TimelineConfig(_Section):
    """One evaluation: rest (valves OFF), the law runs, settle (not in J), window T."""

    settle_s: float = Field(0.5, ge=0.0, le=600.0, allow_inf_nan=False)
    window_s: float = Field(10.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    rest_s: float = Field(
        1.0, ge=0.0, le=600.0, allow_inf_nan=False, description="1 s simulated; 6 s on the rig"
    )
    baseline_window_s: float = Field(10.0, gt=0.0, le=3600.0, allow_inf_nan=False)
    baseline_every_generation: bool = Field(
        True, description="measure the unforced flow before each generation"
    )

    @model_validator(mode="after")
    def _baseline_long_enough(self) -> TimelineConfig:
        if self.baseline_window_s < self.window_s:
            raise ValueError(
                f"baseline_window_s ({self.baseline_window_s}) is shorter than window_s "
                f"({self.window_s}); the baseline must average at least one window"
            )
        return self


class RefinementsConfig(_Section):
    """The paper's experimental refinements (section 3.4), each switchable."""

    pre_evaluation: bool = Field(
        True, description="penalise laws whose command is constant on the unforced trace"
    )
    pre_evaluation_s: float = Field(1.0, gt=0.0, le=60.0, allow_inf_nan=False)
    penalty_cost: float = Field(10.0, gt=0.0, allow_inf_nan=False)
    reevaluate_repeats: bool = Field(
        True, description="a law met again in a later generation is evaluated again"
    )
    average_all_evaluations: bool = Field(
        True, description="cost = mean of every evaluation of the law so far"
    )
    harmonic_equivalence: Literal["off", "report", "merge"] = Field(
        "report",
        description="harmonic-only laws with identical commands: record (report) or share evaluations "
        "(merge)",
    )
    feedback_equivalence: Literal["off", "report", "merge"] = Field(
        "report",
        description="feedback laws with identical commands on the first unforced trace: record (report) "
        "or share evaluations (merge)",
    )
    redraw_tries: int = Field(
        50,
        ge=0,
        le=10_000,
        description="generation 1: draws again a random law constant or repeating commands (0: off)",
    )
    distinct_offspring: bool = Field(
        False,
        description="later generations: a crossover or mutation child that is constant or repeats "
        "another's commands is replaced by a new mutation (up to redraw_tries times)",
    )
    reevaluate_top: int = Field(5, ge=0, le=100_000)
    reevaluations: int = Field(5, ge=0, le=1000)
    max_reruns: int = Field(
        3, ge=0, le=100, description="re-runs of an invalid result before it is penalised"
    )


class ExpressionSeed(_Section):
    """A law given as an expression (Heaviside implied); for 4 outputs, one or four expressions."""

    expression: str | list[str]

    @field_validator("expression")
    @classmethod
    def _not_empty(cls, value: str | list[str]) -> str | list[str]:
        texts = [value] if isinstance(value, str) else value
        if not texts or any(not text.strip() for text in texts):
            raise ValueError("expression is empty; give a law such as 'h5/h8 - 0.622'")
        return value


class CampaignSeed(_Section):
    """Laws taken from the last ranked generation of an earlier campaign's store."""

    store: str = Field(min_length=1)
    top: int = Field(1, ge=1, le=100_000)


class SeedingConfig(_Section):
    """Laws put into the first generation (always evaluated again; literals join the constant table)."""

    expressions: list[ExpressionSeed] = Field(default_factory=list)
    campaigns: list[CampaignSeed] = Field(default_factory=list)
    periodic_grid: Literal["none", "paper", "all"] = Field(
        "none",
        description="periodic forcing laws H(h_j - c): the paper's cases or every whole-sample duty",
    )


class StoppingConfig(_Section):
    """When to stop; checked after each generation (the first criterion met ends the campaign).

    TOML has no null: 0 disables a count or budget criterion; leave ``target_j`` out to disable it.
    """

    generations: int = Field(5, ge=0, le=100_000, description="generations to run (0: no limit)")
    target_j: FiniteFloat | None = Field(None, description="stop once the best cost is at or below this J")
    no_improvement_generations: int = Field(
        0, ge=0, le=100_000, description="stop after k generations without improvement"
    )
    min_improvement: float = Field(
        0.0, ge=0.0, allow_inf_nan=False, description="what counts as an improvement of J"
    )
    max_evaluations: int = Field(0, ge=0, description="evaluation budget (0: none)")
    max_wall_time_s: float = Field(
        0.0, ge=0.0, allow_inf_nan=False, description="wall-time budget over all runs (0: none)"
    )

    @model_validator(mode="after")
    def _ends(self) -> StoppingConfig:
        if not (
            self.generations
            or self.no_improvement_generations
            or self.max_evaluations
            or self.max_wall_time_s
        ):
            raise ValueError(
                "no stopping criterion bounds the campaign; set generations, "
                "no_improvement_generations, max_evaluations or max_wall_time_s above 0"
            )
        return self


class TracesConfig(_Section):
    """Sensor traces kept in the store: a short one per evaluation, full ones for the best laws."""

    short_s: float = Field(1.0, ge=0.0, le=60.0, allow_inf_nan=False, description="0 keeps none")
    short_for_reevaluations: bool = Field(
        False, description="also keep short traces of the top-N re-evaluations"
    )
    full_top: int = Field(
        1,
        ge=0,
        le=1000,
        description="best laws per generation whose re-evaluation keeps the full window",
    )
    compression_level: int = Field(1, ge=0, le=9)


class PlantSection(_Section):
    """The simulated plant of batch evaluators: a file and variant, then overrides (PlantConfig names).

    ``file`` (a TOML with a ``[plant]`` table and ``[plant.variants.NAME]`` tables) and
    ``variant`` are resolved when the configuration is loaded: their values join
    ``overrides`` (which win) and ``source`` records where they came from, so a stored
    campaign keeps the plant it started with even if the file changes.
    """

    file: str | None = Field(
        None, description="plant TOML ([plant], [plant.variants.NAME]); resolved at load"
    )
    variant: str = Field("default", description="variant of file (or a built-in: default, bistable)")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description="PlantConfig keys: lgpc config --plant"
    )
    source: str = Field("", description="where file/variant values came from (set when resolved)")

    @model_validator(mode="before")
    @classmethod
    def _resolve_file_and_variant(cls, data: Any) -> Any:
        if not isinstance(data, dict) or (
            data.get("file") is None and data.get("variant", "default") == "default"
        ):
            return data
        from learner.plant_config import plant_differences

        file, variant = data.get("file"), str(data.get("variant", "default"))
        user = data.get("overrides", {})
        if not isinstance(user, dict):
            return data
        try:
            merged = {**plant_differences(file, variant), **user}
        except ConfigError as exc:
            raise ValueError(str(exc)) from None
        rest = {k: v for k, v in data.items() if k not in ("file", "variant", "overrides", "source")}
        return {**rest, "overrides": merged, "source": f"{file or 'built-in'} variant {variant}"}

    @field_validator("overrides")
    @classmethod
    def _valid_plant(cls, value: dict[str, Any]) -> dict[str, Any]:
        from sim_plant.config import PlantConfig

        try:
            PlantConfig().with_overrides(**value)
        except ValidationError as exc:
            from learner.plant_keys import format_plant_error

            raise ValueError(format_plant_error(exc, "", ".")) from None
        return value


class EnergyConfig(_Section):
    """C_mu and P_s of each evaluation, for the energy-aware objectives and the report's Pareto front."""

    gamma: float = Field(
        10.0, ge=0.0, allow_inf_nan=False, description='weight of C_mu in objective = "J + gamma*C_mu"'
    )
    c_mu_source: Literal["auto", "plant", "calibration"] = Field(
        "auto",
        description="plant: the simulated plant's energetics; calibration: duty cycles and "
        "jet_velocity_m_s; auto: plant when the result carries it, else calibration",
    )
    jet_velocity_m_s: float = Field(
        0.0,
        ge=0.0,
        le=1000.0,
        allow_inf_nan=False,
        description="rig: jet velocity of an open valve (0: none)",
    )
    air_density_kg_m3: float = Field(1.225, gt=0.0, le=10.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _calibrated(self) -> EnergyConfig:
        if self.c_mu_source == "calibration" and self.jet_velocity_m_s <= 0.0:
            raise ValueError(
                'c_mu_source = "calibration" needs jet_velocity_m_s > 0 (the measured jet velocity of an '
                "open valve)"
            )
        return self


class CampaignConfig(_Section):
    """A whole campaign: the law class, evolution, timeline, refinements, seeding, stopping."""

    preset: str | None = Field(None, description="name of the preset these values started from")
    description: str = ""
    objective: Literal["J", "J + gamma*C_mu", "P_s"] = Field(
        "J", description="ranking cost: J (the paper), J + gamma C_mu, or P_s (cost 1 - P_s)"
    )
    laws: LawsConfig
    evolution: EvolutionConfig = Field(default_factory=EvolutionConfig)
    timeline: TimelineConfig = Field(default_factory=TimelineConfig)
    refinements: RefinementsConfig = Field(default_factory=RefinementsConfig)
    seeding: SeedingConfig = Field(default_factory=SeedingConfig)
    stopping: StoppingConfig = Field(default_factory=StoppingConfig)
    traces: TracesConfig = Field(default_factory=TracesConfig)
    plant: PlantSection = Field(default_factory=PlantSection)
    energy: EnergyConfig = Field(default_factory=EnergyConfig)

    @model_validator(mode="after")
    def _seeding_fits(self) -> CampaignConfig:
        if self.seeding.periodic_grid != "none":
            if self.laws.n_outputs != 1:
                raise ValueError(
                    "seeding.periodic_grid needs laws.n_outputs = 1 (periodic forcing drives all edges)"
                )
            missing = [f"h{j}" for j in range(1, 10) if f"h{j}" not in self.laws.inputs]
            if missing:
                raise ValueError(f"seeding.periodic_grid needs harmonic inputs {missing} in laws.inputs")
            if "-" not in self.laws.operators:
                raise ValueError("seeding.periodic_grid builds H(h_j - c): laws.operators must include '-'")
        return self

    def fingerprint(self, ignore_stopping: bool = True) -> str:
        """Hash of everything that shapes the campaign (stopping criteria may change on resume)."""
        data = self.model_dump(mode="json")
        if ignore_stopping:
            data.pop("stopping")
        data.pop("description")
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:32]

    def to_json(self) -> str:
        """Canonical JSON (the store keeps it)."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True)


def _campaign_keys() -> list[str]:
    """Every key of a campaign configuration (for "did you mean" on a misspelt one)."""
    keys = list(CampaignConfig.model_fields)
    for field in CampaignConfig.model_fields.values():
        annotation = field.annotation
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            keys += list(annotation.model_fields)
    return keys


def merge_tables(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """Deep merge of TOML tables: keys of ``override`` win; nested tables merge."""
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge_tables(merged[key], value)
        else:
            merged[key] = value
    return merged


def validate_config(data: dict[str, Any], source: str = "config") -> CampaignConfig:
    """Validate a mapping; raise ConfigError naming every bad key or value."""
    try:
        return CampaignConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(
            f"{source} is invalid: {format_validation_error(exc, known=_campaign_keys())}"
        ) from None


def toml_dumps(data: dict[str, Any]) -> str:
    """TOML text of a nested mapping of scalars, lists and tables (arrays of tables for lists of maps)."""
    lines: list[str] = []
    _emit_table(lines, [], data)
    return "\n".join(lines).strip() + "\n"


def _emit_table(lines: list[str], path: list[str], table: dict[str, Any]) -> None:
    scalars = {
        k: v for k, v in table.items() if v is not None and not _is_table(v) and not _is_table_array(v)
    }
    for key, value in scalars.items():
        lines.append(f"{_key(key)} = {_value(value)}")
    for key, value in table.items():
        if value is None:
            lines.append(f"# {_key(key)} = (unset)")
    for key, value in table.items():
        if _is_table(value):
            lines.append("")
            lines.append(f"[{'.'.join(_key(p) for p in [*path, key])}]")
            _emit_table(lines, [*path, key], value)
        elif _is_table_array(value):
            for item in value:
                lines.append("")
                lines.append(f"[[{'.'.join(_key(p) for p in [*path, key])}]]")
                _emit_table(lines, [*path, key], item)


def _is_table(value: Any) -> bool:
    return isinstance(value, dict)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(item, dict) for item in value)


def _key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else json.dumps(key)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"TOML cannot hold {value!r}")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(item) for item in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + "}"
    raise ValueError(f"TOML cannot hold {type(value).__name__}")
