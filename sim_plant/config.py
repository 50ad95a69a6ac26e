"""The plant's validated configuration: every parameter of sim_plant_model.md, by name.

Names follow the note's symbols in snake case, with a unit suffix where the quantity has
a unit (``tau_c_s`` is tau_c in seconds, ``ps_bar`` is Ps in bar). Defaults are the
note's values. Named variants are overrides of a base configuration declared in data
(``PlantCatalog``), so a variant needs no code.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Fraction = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]

N_TAPS: int = 16
N_EDGES: int = 4

DEFAULT_TAP_Y: tuple[float, ...] = (
    0.0,
    0.0,
    0.0,
    0.0,
    0.3,
    0.3,
    0.3,
    0.3,
    -0.3,
    -0.3,
    -0.3,
    -0.3,
    0.45,
    0.45,
    -0.45,
    -0.45,
)
DEFAULT_TAP_Z: tuple[float, ...] = (
    0.90,
    0.63,
    0.37,
    0.10,
    0.90,
    0.63,
    0.37,
    0.10,
    0.90,
    0.63,
    0.37,
    0.10,
    0.75,
    0.25,
    0.75,
    0.25,
)
DEFAULT_FIR_TAPS: tuple[float, ...] = (
    0.024716,
    0.009711,
    0.026429,
    0.027521,
    0.035200,
    0.061801,
    0.156435,
    0.316374,
    0.156435,
    0.061801,
    0.035200,
    0.027521,
    0.026429,
    0.009711,
    0.024716,
)
DEFAULT_NOISE_TAP_FACTORS: tuple[float, ...] = (
    1.0,
    1.0,
    1.5,
    0.8,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
)
Y2_REF_DEFAULT: float = 0.880
"""Unforced mean of y_w^2 of the discrete bistable model at the default alpha_w, D_w, dt:
0.880 +- 0.002, measured with ``sim_plant.calibration.calibrate_y2_ref(seeds=range(32),
seconds=500)`` (the continuous double well gives 0.882)."""


class PlantConfig(BaseModel):
    """Every parameter of the reduced-order Ahmed-body model (sim_plant_model.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # Flow, body and sampling
    u_inf_m_s: Positive = 15.0
    height_m: Positive = 0.297
    width_m: Positive = 0.350
    dt_s: Positive = 0.5e-3
    n_substeps: int = Field(4, ge=1, le=64, description="actuator/Coanda Euler sub-steps per sample")

    # Actuator (section 1)
    valve_delay_samples: int = Field(2, ge=0, le=32, description="mechanical delay inside the plant")
    tau_c_s: Positive = 0.2e-3
    tau_cc_s: Positive = 0.3e-3
    x_on: Finite = 0.25
    x_span: Positive = 0.5
    tau_x_s: Positive = 0.1e-3
    tau_xc_s: Positive = 0.25e-3
    tau_r_s: Positive = 2e-3
    rho_v: NonNegative = 1.25
    v_ref_m_s: NonNegative = Field(21.0, description="jet velocity per sqrt(bar) of line pressure")
    tau_j_s: Positive = 0.1e-3
    v_a_m_s: Positive = 15.0
    v_br_m_s: Positive = 60.0
    coanda_radius_m: Positive = Field(9e-3, description="l = pi * radius / 2 is the Coanda arc")
    k_f: NonNegative = 1.0
    tau_det_s: Positive = 0.8e-3
    q_open_threshold: Finite = Field(0.5, description="q decays while the valve opening x exceeds this")
    tau_q_s: Positive = 0.6e-3
    tau_qr_s: Positive = 0.5e-3
    w_qs: Fraction = 0.05
    tau_del_s: Positive = 4e-3
    f_r_hz: Positive = 360.0
    zeta_r: NonNegative = 0.12
    ps_bar: Positive = Field(4.0, description="supply pressure Ps (the paper's P0^i)")
    ps_nom_bar: Positive = Field(4.0, description="Ps_nom: fixes beta; a supply sweep varies ps_bar only")
    p0c_bar: Positive = Field(1.4, description="reservoir pressure under continuous blowing")
    tau_s_s: Positive = 0.15
    slit_width_m: Positive = 1e-3

    # Wake (section 2)
    st_s: Positive = 0.2
    st_f: Positive = 0.4
    st_b: Positive = 0.1
    sigma_a: Finite = 10.0
    l_a: Positive = 10.0
    d_a: NonNegative = 3.0
    g_mf: Finite = 4.0
    k_p: Finite = 52.0
    tau_ms_s: Positive = 0.1
    q_f: Positive = 0.7
    g_f: Finite = 1.0
    zeta_b: Positive = 0.25
    sigma_b: NonNegative = 1.0
    sigma_d: NonNegative = 0.001
    tau_dr_s: Positive = 5.0
    bistable: bool = Field(False, description="optional lateral bistability y_w (for multiple-input laws)")
    alpha_w: Finite = 10.0
    d_w: NonNegative = 0.9
    k_w: Finite = 60.0
    y_w0: Finite = Field(1.0, description="start of y_w (+1 or -1)")
    c_w: Finite = 0.06
    y2_ref: Finite = Y2_REF_DEFAULT
    a_w: Finite = 0.03
    c_b0: Positive = 0.20
    c_a: Finite = 0.12
    a2_ref: Positive = 1.25
    c_f: Finite = 0.3
    c_bt: Finite = 0.0713
    d_sat: Positive = 0.057
    cd_u: Positive = Field(0.30, description="C_D = cd_u (cd_a + cd_b J)")
    cd_a: Finite = 0.33
    cd_b: Finite = 0.67

    # Taps and sensors (section 3)
    tap_y: tuple[Finite, ...] = Field(DEFAULT_TAP_Y, description="y/W of taps s1..s16 (+y is left)")
    tap_z: tuple[Finite, ...] = Field(DEFAULT_TAP_Z, description="z/H of taps s1..s16, from the lower edge")
    cm_0: Finite = 0.20
    cm_z: Finite = 0.07
    cm_y: Finite = 0.04
    phi_b_z0: Finite = 0.37
    phi_b_width: Positive = 0.32
    phi_b_y: Finite = 0.5
    phi_y_scale: Positive = 0.3
    phi_f_base: Finite = 0.7
    phi_f_amp: Finite = 0.6
    phi_f_width: Positive = 0.35
    phi_w_scale: Positive = 0.45
    wr_edge_gains: tuple[Finite, Finite, Finite, Finite] = (0.6, 1.0, 0.8, 0.8)
    lambda_r: Positive = 0.12
    n_fd: int = Field(1, ge=0, le=32, description="extra delay of the fast response r_e, samples")
    an_base: Finite = 0.6
    an_amp: Finite = 0.8
    an_width: Positive = 0.45
    an_y: Finite = 0.6
    noise_tap_factors: tuple[Finite, ...] = DEFAULT_NOISE_TAP_FACTORS
    f_cn_hz: Positive = 80.0
    rho_n: Fraction = 0.3
    a_b: Finite = 0.07
    a_z: Finite = 0.006
    a_y: Finite = 0.03
    a_f: Finite = 0.02
    a_fr: Finite = 2.0
    g_r: Finite = 0.25
    a_n: NonNegative = 0.03
    fir_taps: tuple[Finite, ...] = Field(DEFAULT_FIR_TAPS, min_length=1, max_length=64)
    electronic_noise_cp: NonNegative = 0.0045

    @field_validator("tap_y", "tap_z", "noise_tap_factors")
    @classmethod
    def _sixteen(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if len(value) != N_TAPS:
            raise ValueError(f"{len(value)} values given; give one per tap ({N_TAPS}, s1..s16 in order)")
        return value

    @field_validator("fir_taps")
    @classmethod
    def _unit_dc_gain(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        total = math.fsum(value)
        if abs(total) < 1e-6:
            raise ValueError(f"fir_taps sum to {total:g}; the tube filter needs a non-zero DC gain (about 1)")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> PlantConfig:
        if not self.ps_nom_bar > self.p0c_bar:
            raise ValueError(
                f"ps_nom_bar ({self.ps_nom_bar}) must exceed p0c_bar ({self.p0c_bar}): "
                "beta = (Ps_nom/P0c - 1)(1 + rho_v)/tau_s must be positive"
            )
        h = self.dt_s / self.n_substeps
        stiff = {
            "tau_c_s": h / self.tau_c_s,
            "tau_cc_s": h / self.tau_cc_s,
            "tau_x_s": h / self.tau_x_s,
            "tau_xc_s": h / self.tau_xc_s,
            "tau_j_s": h / self.tau_j_s,
            "tau_det_s": h / self.tau_det_s,
            "tau_q_s": h / self.tau_q_s,
            "tau_qr_s": h / self.tau_qr_s,
            "tau_del_s": h / self.tau_del_s,
            "tau_r_s": h * (1.0 + self.rho_v * 1.1) / self.tau_r_s,
            "tau_s_s": self.dt_s / self.tau_s_s,
            "tau_ms_s": self.dt_s / self.tau_ms_s,
            "tau_dr_s": self.dt_s / self.tau_dr_s,
        }
        for name, factor in stiff.items():
            if not factor < 2.0:
                raise ValueError(
                    f"{name} = {getattr(self, name)} s gives an explicit Euler factor of {factor:.3g} "
                    f"(>= 2, unstable) at dt_s = {self.dt_s} with {self.n_substeps} sub-steps; "
                    "use a larger time constant or more sub-steps"
                )
        w_r = 2 * math.pi * self.f_r_hz
        if not h * w_r < 1.0:
            raise ValueError(
                f"f_r_hz = {self.f_r_hz} is too high for the semi-implicit update at h = {h:g} s "
                f"(h w_r = {h * w_r:.3g} must be below 1); lower f_r_hz or add sub-steps"
            )
        return self

    @property
    def substep_s(self) -> float:
        """h = dt / n_substeps, the actuator's Euler step."""
        return self.dt_s / self.n_substeps

    @property
    def edge_weights(self) -> tuple[float, float, float, float]:
        """w_e = [W, W, H, H] / (2 (W + H)): top, bottom, left, right."""
        perimeter = 2.0 * (self.width_m + self.height_m)
        w, h = self.width_m / perimeter, self.height_m / perimeter
        return (w, w, h, h)

    @property
    def jet_area_ratio(self) -> float:
        """S_jet / S = slit width * 2 (H + W) / (H W) (0.01245 by default)."""
        return self.slit_width_m * 2.0 * (self.height_m + self.width_m) / (self.height_m * self.width_m)

    @property
    def sample_rate_hz(self) -> float:
        """1 / dt."""
        return 1.0 / self.dt_s

    def strouhal(self, frequency_hz: float) -> float:
        """St_H = f H / U."""
        return frequency_hz * self.height_m / self.u_inf_m_s

    def drag_coefficient(self, j: float) -> float:
        """C_D = cd_u (cd_a + cd_b J), back-derived from the paper's A_e and P_s."""
        return self.cd_u * (self.cd_a + self.cd_b * j)

    def with_overrides(self, **overrides: Any) -> PlantConfig:
        """A validated copy with some parameters changed (unknown names are errors)."""
        return PlantConfig.model_validate({**self.model_dump(), **overrides})


BUILTIN_VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "bistable": {"bistable": True},
}
"""Variants every catalog knows; a catalog's own entries override these names."""


class PlantCatalog(BaseModel):
    """A base configuration plus named variants, each a set of overrides (pure data).

    TOML layout::

        [plant]            # overrides of the defaults for every variant
        ps_bar = 4.0
        [plant.variants.low_supply]
        ps_bar = 1.8
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    base: PlantConfig = Field(default_factory=PlantConfig)
    variants: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _variants_valid(self) -> PlantCatalog:
        for name, overrides in self.variants.items():
            try:
                self.base.with_overrides(**overrides)
            except ValidationError as exc:
                raise ValueError(f"plant variant {name!r} is invalid: {exc}") from None
        return self

    @property
    def names(self) -> list[str]:
        """Every variant name this catalog resolves."""
        return sorted({*BUILTIN_VARIANTS, *self.variants})

    def resolve(self, name: str = "default") -> PlantConfig:
        """The configuration of variant ``name`` (built-in or declared)."""
        if name in self.variants:
            return self.base.with_overrides(**self.variants[name])
        if name in BUILTIN_VARIANTS:
            return self.base.with_overrides(**BUILTIN_VARIANTS[name])
        raise KeyError(f"unknown plant variant {name!r}; known variants: {', '.join(self.names)}")

    @classmethod
    def from_mapping(cls, data: dict[str, Any]) -> PlantCatalog:
        """Build from a ``[plant]`` table: its ``variants`` sub-table, the rest as the base."""
        table = dict(data)
        variants = table.pop("variants", {})
        return cls(base=PlantConfig.model_validate(table), variants=variants)

    @classmethod
    def from_toml(cls, path: str | Path) -> PlantCatalog:
        """Load the ``[plant]`` table of a TOML file (a file without one gives the defaults)."""
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
        return cls.from_mapping(data.get("plant", {}))


def load_plant_config(path: str | Path | None = None, variant: str = "default") -> PlantConfig:
    """The configuration of ``variant`` from the ``[plant]`` table of ``path`` (defaults if None)."""
    catalog = PlantCatalog() if path is None else PlantCatalog.from_toml(path)
    return catalog.resolve(variant)
