"""SimulatedDaq: the reduced-order plant (sim_plant) behind the DaqBackend interface.

Each ``read_into`` advances the plant one 0.5 ms sample with the lines of the last
``write`` and returns the recorded Cp as volts through the rig's calibration, so the loop
turns them back into the same Cp. The command written after reading sample k reaches the
plant at sample k + 1 (the one-sample output latch of the hardware's DO clock); the plant
adds its own 2-sample valve delay. The software clock is the loop's: this back end is not
hardware timed and ``read_into`` never waits (paced or unpaced is the loop's choice).

Channels, in the rig's analog order: 16 sensors (volts = (Cp - bias_i) / scale_i with
``RigConfig.cp_calibration(q)``), then the Pitot channel if configured (it reads q), then
the auxiliaries: role ``reservoir_pressure`` reads the plant's P0 in bar
(volts = P0 / gain_per_v + offset_v), any other role reads 0 in its unit (volts = offset_v).
Volts are not clipped to a channel's range, so the loop's range check sees an out-of-range value.

Fused loops: ``simulated_read`` is the njit body of ``read_into``; a caller's own njit loop
can call it and then the tick kernel, on the ``PlantState`` ``fused_state(volts)`` returns.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hw_drivers.base import DaqReadError, DaqWriteError
from protocol.constants import N_SENSORS, N_VALVE_LINES
from protocol.rig import RigConfig
from sim_plant import keep_alive, plant_jit
from sim_plant import layout as PL
from sim_plant.config import PlantConfig
from sim_plant.model import plant_step
from sim_plant.plant import new_plant_state
from sim_plant.state import PlantState

DEFAULT_Q_PA: float = 137.8
"""q = 0.5 rho U^2 at 15 m/s, used when the rig measures q with a Pitot tube."""

C_GAIN = 0  # rows of the conversion table: volts_j = offset_j + gain_j * y_j (sensors) ...
C_OFFSET = 1
C_P0 = 2  # ... + p0_j * P0 (auxiliaries)
N_CONVERSION_ROWS = 3


@plant_jit
def simulated_read(plant: PlantState) -> None:
    """Step the plant with its latched lines and write every analog channel into ``plant.volts``."""
    plant_step(plant)
    cp = plant.cp
    conversion = plant.conversion
    volts = plant.volts
    p0 = plant.diag[PL.D_P0]
    for j in range(conversion.shape[1]):
        value = conversion[C_OFFSET, j] + conversion[C_P0, j] * p0
        if j < 16:
            value += conversion[C_GAIN, j] * cp[j]
        volts[j] = value
    keep_alive(plant, cp, conversion, volts)


def conversion_table(rig: RigConfig, q_pa: float) -> NDArray[np.float64]:
    """Per analog channel: volts = offset + gain * Cp (sensors) + p0 * P0 (reservoir auxiliary)."""
    table = np.zeros((N_CONVERSION_ROWS, rig.n_analog), dtype=np.float64)
    scale, bias = rig.cp_calibration(q_pa)
    for i in range(N_SENSORS):
        table[C_GAIN, i] = 1.0 / scale[i]
        table[C_OFFSET, i] = -bias[i] / scale[i]
    j = N_SENSORS
    if rig.q.pitot is not None:
        pitot = rig.q.pitot
        table[C_OFFSET, j] = q_pa / pitot.gain_pa_per_v + pitot.offset_v + pitot.wind_off_zero_v
        j += 1
    for aux in rig.auxiliary:
        table[C_OFFSET, j] = aux.offset_v
        if aux.role == "reservoir_pressure":
            if aux.gain_per_v == 0.0:
                raise ValueError(f"auxiliary {aux.name!r}: gain_per_v is 0; give the bar per volt")
            table[C_P0, j] = 1.0 / aux.gain_per_v
        j += 1
    return table


def _bindable(volts: NDArray[np.float64], shape: tuple[int, ...]) -> bool:
    """Whether ``simulated_read`` can write ``volts`` directly (else it is filled by a copy)."""
    return volts.shape == shape and bool(volts.flags.c_contiguous) and bool(volts.flags.writeable)


class SimulatedDaq:
    """The plant behind the DAQ interface; software clock, one-sample output latch."""

    def __init__(
        self,
        rig: RigConfig | None = None,
        plant_config: PlantConfig | None = None,
        seed: int = 0,
        multi_input: bool = True,
        q_pa: float | None = None,
        paced: bool = True,
    ) -> None:
        self.rig = rig if rig is not None else RigConfig()
        self.plant_config = plant_config if plant_config is not None else PlantConfig()
        if q_pa is None:
            q_pa = self.rig.q.q_pa if self.rig.q.kind == "constant" and self.rig.q.q_pa else DEFAULT_Q_PA
        if not (np.isfinite(q_pa) and q_pa > 0):
            raise ValueError(f"q_pa = {q_pa!r}; the simulated flow needs a positive dynamic pressure in Pa")
        self.q_pa = float(q_pa)
        self.multi_input = multi_input
        self.paced = paced
        self.seed = seed
        self._state = new_plant_state(
            self.plant_config,
            seed,
            multi_input,
            conversion_table(self.rig, self.q_pa),
            np.zeros(self.rig.n_analog),
        )
        self._started = False
        self._samples = 0

    @property
    def hardware_timed(self) -> bool:
        """Always False: the loop's software clock paces this back end."""
        return False

    @property
    def n_analog(self) -> int:
        """Sensors, then Pitot (if any), then auxiliaries, as the rig lists them."""
        return self.rig.n_analog

    @property
    def late_samples(self) -> int:
        """A simulated plant never misses a sample."""
        return 0

    @property
    def samples_read(self) -> int:
        """Samples stepped since construction or the last ``reset``."""
        return self._samples

    @property
    def cp(self) -> NDArray[np.float64]:
        """The 16 recorded Cp of the last sample (before the volts conversion)."""
        cp: NDArray[np.float64] = self._state.cp
        return cp

    @property
    def diag(self) -> NDArray[np.float64]:
        """Plant diagnostics of the last sample (columns sim_plant.layout.DIAG_NAMES)."""
        diag: NDArray[np.float64] = self._state.diag
        return diag

    @property
    def latched_lines(self) -> NDArray[np.uint8]:
        """The lines the next sample will apply."""
        latch: NDArray[np.uint8] = self._state.latch
        return latch

    def set_q_pa(self, q_pa: float) -> None:
        """Change the simulated flow's dynamic pressure from the next sample on (sensors and Pitot).

        The conversion table is rewritten in place, so fused loops holding it see the change.
        """
        if not (np.isfinite(q_pa) and q_pa > 0):
            raise ValueError(f"q_pa = {q_pa!r}; the simulated flow needs a positive dynamic pressure in Pa")
        self._state.conversion[:] = conversion_table(self.rig, float(q_pa))
        self.q_pa = float(q_pa)

    def fused_state(self, volts: NDArray[np.float64]) -> PlantState:
        """The live plant (share it; do not copy) with ``volts`` as the buffer ``simulated_read`` fills.

        ``volts`` must be float64[n_analog]; the structure shares every other array with this DAQ.
        """
        if volts.dtype != np.float64 or volts.shape != (self.rig.n_analog,):
            raise ValueError(
                f"volts buffer is {volts.dtype}{list(volts.shape)}; "
                f"give float64[{self.rig.n_analog}] (one value per analog channel)"
            )
        if volts is self._state.volts:
            return self._state
        return self._state.replace(volts=volts)

    def reset(self, seed: int | None = None) -> None:
        """The plant back to its initial state (reseeded), lines OFF."""
        if seed is not None:
            self.seed = seed
        fresh = new_plant_state(self.plant_config, self.seed, self.multi_input)
        for name in ("xf", "xi", "rng"):
            getattr(self._state, name)[:] = getattr(fresh, name)
        self._state.latch[:] = 0
        self._samples = 0

    def start(self) -> None:
        """Valves OFF; ready to read. The plant keeps its state across start/close."""
        self._state.latch[:] = 0
        self._started = True

    def read_into(self, volts: NDArray[np.float64]) -> int:
        """Advance the plant one sample with the latched lines; fill ``volts``; return 1."""
        if not self._started:
            raise DaqReadError("SimulatedDaq is not started; call start() first", 0)
        if volts.shape[0] < self.rig.n_analog or volts.dtype != np.float64:
            raise DaqReadError(
                f"read buffer is {volts.dtype}[{volts.shape[0]}]; give float64[>= {self.rig.n_analog}]", 0
            )
        state = self._state
        if volts is not state.volts and _bindable(volts, state.volts.shape):
            state = self._state = state.replace(volts=volts)  # the loop reads into one buffer: bound once
        simulated_read(state)
        if volts is not state.volts:
            volts[: self.rig.n_analog] = state.volts
        self._samples += 1
        return 1

    def write(self, lines: NDArray[np.uint8]) -> None:
        """Latch the 4 lines; the plant applies them at the next sample."""
        if lines.shape != (N_VALVE_LINES,):
            raise DaqWriteError(
                f"lines have shape {lines.shape}; give {N_VALVE_LINES} values (top, bottom, left, right)"
            )
        if not self.multi_input and not (lines[0] == lines[1] == lines[2] == lines[3]):
            raise DaqWriteError(
                f"single-input simulated plant got lines {list(map(int, lines))}; build "
                "SimulatedDaq(multi_input=True) to drive the edges independently"
            )
        latch = self._state.latch
        for e in range(N_VALVE_LINES):
            latch[e] = 1 if lines[e] else 0

    def safe_state(self) -> None:
        """Every line OFF from the next sample on. Never raises."""
        self._state.latch[:] = 0

    def close(self) -> None:
        """Lines OFF and stop reading. Idempotent."""
        self.safe_state()
        self._started = False
