"""Presets for the input classes of the paper's figure "Synthesis", each with its own bounds.

``generalized`` is the paper's generalized non-autonomous control (section 6.3): SIMO+h*.

A preset is a plain TOML table; a config file overrides any part of it. Instruction
bounds are the paper's 5..30 except where it says otherwise (SIMO: 20..50).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from learner.config import CampaignConfig, merge_tables, toml_dumps, validate_config
from learner.errors import ConfigError
from learner.validation import read_toml

HARMONICS = [f"h{j}" for j in range(1, 10)]
FLUCTUATIONS = [f"s'{i}" for i in range(1, 13)]
MORLET_S4 = [f"shat4_{k}" for k in range(1, 6)] + ["sbar4", "s'4"]
H_STAR = "h7"
"""h* = sin(2 pi f* t), f* the frequency of the optimal SIPF b* (St_H 6.6: h7, paper section 6.3)."""

BEST_SIMFF = "h5/h8 - 0.622"
BEST_SIMO = "tanh(tanh(s'4)) - 0.1"
BEST_SISO = "tanh(shat4_4) - 0.13"


def _sipf() -> dict[str, Any]:
    from learner.periodic import periodic_grid

    cases = len(periodic_grid("paper"))
    return {
        "description": (
            "SIPF: the periodic-forcing reference, H(h_j - c) at the paper's (St_H, duty) cases; "
            "one generation, the best five re-evaluated"
        ),
        "laws": {"inputs": HARMONICS, "min_instructions": 1, "max_instructions": 1},
        "evolution": {"population": cases, "tournament": min(7, cases)},
        "seeding": {"periodic_grid": "paper"},
        "stopping": {"generations": 1},
    }


_PRESETS: dict[str, tuple[str, Any]] = {
    "SIPF": ("SIPF", _sipf),
    "SIMFF": (
        "SIMFF",
        lambda: {
            "description": "SIMFF: single-input multi-frequency forcing b = K(h1..h9) (paper section 5)",
            "laws": {"inputs": HARMONICS},
        },
    ),
    "SIMO": (
        "SIMO",
        lambda: {
            "description": "SIMO: one command from the fluctuations s'1..s'12 (paper section 6.1)",
            "laws": {"inputs": FLUCTUATIONS, "min_instructions": 20, "max_instructions": 50},
        },
    ),
    "SISO": (
        "SISO",
        lambda: {
            "description": (
                "SISO: one command from s4 through the Morlet filters, sbar4 and s'4 (paper 6.2, appendix B)"
            ),
            "laws": {"inputs": MORLET_S4},
        },
    ),
    "MIMFF": (
        "MIMFF",
        lambda: {
            "description": "MIMFF: four independent edges from h1..h9, seeded with the best SIMFF law",
            "laws": {"inputs": HARMONICS, "n_outputs": 4},
            "seeding": {"expressions": [{"expression": BEST_SIMFF}]},
        },
    ),
    "MIMO": (
        "MIMO",
        lambda: {
            "description": "MIMO: four independent edges from s'1..s'12, seeded with the best SIMO law",
            "laws": {
                "inputs": FLUCTUATIONS,
                "n_outputs": 4,
                "min_instructions": 20,
                "max_instructions": 50,
            },
            "seeding": {"expressions": [{"expression": BEST_SIMO}]},
        },
    ),
    "MIMO-BISTABLE": ("MIMO-bistable", lambda: _mimo_bistable()),
    "MISO": (
        "MISO",
        lambda: {
            "description": (
                "MISO: four independent edges from the Morlet-filtered s4, seeded with the best SISO law"
            ),
            "laws": {"inputs": MORLET_S4, "n_outputs": 4},
            "seeding": {"expressions": [{"expression": BEST_SISO}]},
        },
    ),
    "SIMO+H*": ("SIMO+h*", lambda: _with_h_star("SIMO", "SIMO+h*: the fluctuations s'1..s'12 and h*")),
    "SISO+H*": (
        "SISO+h*",
        lambda: _with_h_star("SISO", "SISO+h*: the Morlet-filtered s4, sbar4, s'4 and h*"),
    ),
    "MIMO+H*": ("MIMO+h*", lambda: _with_h_star("MIMO", "MIMO+h*: four edges from s'1..s'12 and h*")),
}

_ALIASES = {"GENERALIZED": "SIMO+H*"}
"""The paper's "generalized non-autonomous control" b = K(s, t) is the sensors plus h* (section 6.3)."""


def _with_h_star(base: str, title: str) -> dict[str, Any]:
    """A feedback class with h* as a supplementary input (paper section 6.3, figure "Synthesis" d, f)."""
    data: dict[str, Any] = _PRESETS[base][1]()
    data["laws"]["inputs"] = [*data["laws"]["inputs"], H_STAR]
    data["description"] = f"{title} (h* = {H_STAR}, St_H 6.6; generalized non-autonomous, paper section 6.3)"
    return data


def _mimo_bistable() -> dict[str, Any]:
    from learner.lgp.edge_gates import GROUP_INPUTS, gated_seeds

    return {
        "description": (
            "MIMO-bistable: four edges from h1..h9 and the tap-group differences dlr, dtb, dlr1s, "
            "dtb1s, seeded with the best SIMFF law on every edge and with edge pairs gated by the "
            "group differences (for a bistable wake; docs/campaign.md)"
        ),
        "laws": {"inputs": HARMONICS + list(GROUP_INPUTS), "n_outputs": 4},
        "seeding": {
            "expressions": [{"expression": BEST_SIMFF}]
            + [{"expression": list(seed.expressions)} for seed in gated_seeds(BEST_SIMFF)]
        },
    }


def preset_names() -> list[str]:
    """Canonical preset names, in the order of the paper's figure "Synthesis"."""
    return [name for name, _ in _PRESETS.values()]


def canonical_name(name: str) -> str:
    """The canonical spelling of a preset name (case-insensitive); ConfigError when unknown."""
    key = name.strip().upper().replace("HSTAR", "H*")
    entry = _PRESETS.get(_ALIASES.get(key, key))
    if entry is None:
        raise ConfigError(
            f"unknown preset {name!r}; use one of {', '.join(preset_names())} (generalized = SIMO+h*)"
        )
    return entry[0]


def preset_data(name: str) -> dict[str, Any]:
    """The preset's TOML table (only what differs from the defaults, plus its name)."""
    canonical = canonical_name(name)
    data: dict[str, Any] = _PRESETS[canonical.upper()][1]()
    data["preset"] = canonical
    return data


def preset_config(name: str) -> CampaignConfig:
    """The preset as a validated CampaignConfig."""
    return validate_config(preset_data(name), f"preset {name}")


def preset_toml(name: str) -> str:
    """The full default TOML of a preset: every key with its value."""
    config = preset_config(name)
    header = (
        f"# lgpc campaign configuration, preset {config.preset}\n"
        f"# {config.description}\n"
        "# Every key is listed with its default; unknown keys are errors. See docs/campaign.md.\n\n"
    )
    return header + toml_dumps(config.model_dump(mode="json"))


def load_config(path: str | Path | None = None, preset: str | None = None) -> CampaignConfig:
    """A preset's defaults, overridden by a TOML file (which may itself name the preset).

    A relative ``[plant] file`` is taken from the config file's folder.
    """
    data: dict[str, Any] = read_toml(path) if path is not None else {}
    plant = data.get("plant")
    if path is not None and isinstance(plant, dict) and isinstance(plant.get("file"), str):
        data["plant"] = {**plant, "file": str(Path(path).parent / Path(plant["file"]).expanduser())}
    named = data.get("preset")
    if preset is not None and named is not None and str(named).lower() != preset.lower():
        raise ConfigError(f"--preset {preset} conflicts with preset = {named!r} in {path}; give one of them")
    name = preset or named
    if name is None and path is None:
        raise ConfigError("give --preset NAME or --config FILE")
    base = preset_data(str(name)) if name is not None else {}
    source = f"config file {str(path)!r}" if path is not None else f"preset {name}"
    return validate_config(merge_tables(base, data), source)
