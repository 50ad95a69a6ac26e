"""What the page's panels show, computed from stored results and traces (JSON-ready dicts).

Traces come from the store's blobs (learner/traces.py decodes them) and, when the store
holds none for an evaluation, from the loop's HDF5 file named by ``trace_ref`` if it is on
this machine. Spectra are Welch PSDs (learner/report/spectra.py, scipy.signal.welch).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learner.dashboard.campaign import CampaignReader
from learner.traces import decode_commands, decode_cp
from protocol.constants import N_SENSORS, N_VALVE_LINES, SAMPLE_RATE_HZ
from sim_plant.config import DEFAULT_TAP_Y, DEFAULT_TAP_Z

SHOWN_SAMPLES = 2000
"""Samples of a trace drawn at full resolution (1 s at 2 kHz); spectra use the whole trace."""
RECENT_COMMAND_SAMPLES = 200
"""Samples of valve commands the current-evaluation panel draws (the last 100 ms stored)."""
SPECTRUM_TAPS = (0, 1, 2, 3)
"""s1..s4, the taps on the symmetry line, as in the report's sensor spectra."""
LINE_NAMES = ("top", "bottom", "left", "right")
LATENESS_EDGES_US = (0.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, math.inf)


def tap_layout() -> list[dict[str, Any]]:
    """The 16 taps' positions on the base (y/W, +y left; z/H from the lower edge), as the plant has them."""
    return [{"name": f"s{i + 1}", "y": DEFAULT_TAP_Y[i], "z": DEFAULT_TAP_Z[i]} for i in range(N_SENSORS)]


def _finite(values: NDArray[np.floating] | list[float], digits: int = 5) -> list[float | None]:
    """Rounded floats for JSON (NaN and infinities as null)."""
    return [round(float(v), digits) if math.isfinite(float(v)) else None for v in np.asarray(values).ravel()]


def stored_trace(
    reader: CampaignReader, idx: int, result: dict[str, Any]
) -> tuple[NDArray[np.float32], NDArray[np.uint8] | None, str] | None:
    """(Cp N x 16, commands N x 4 or None, where from) of one evaluation, or None if none is reachable."""
    row = reader.trace_row(idx)
    if row is not None:
        cp = decode_cp(bytes(row["cp"]), row["n_samples"], row["n_channels"])
        commands = (
            None if row["commands"] is None else decode_commands(bytes(row["commands"]), row["n_samples"])
        )
        return cp, commands, f"the store's {row['kind']} trace"
    trace_ref = result.get("trace_ref")
    if trace_ref and Path(trace_ref).is_file():
        import h5py

        with h5py.File(trace_ref, "r") as handle:
            start = int(handle.attrs.get("window_start", 0))
            count = int(handle.attrs.get("window_samples", handle["cp"].shape[1] - start))
            cp = np.asarray(handle["cp"][:, start : start + count], dtype=np.float32).T
            commands = np.asarray(handle["commands"][:, start : start + count], dtype=np.uint8).T
        return cp, commands, f"the loop's trace file {trace_ref}"
    return None


def current_evaluation(reader: CampaignReader) -> dict[str, Any] | None:
    """The latest finished law evaluation: per-tap mean Cp, duty, recent commands, C_mu and p0."""
    latest = reader.latest_result("law")
    if latest is None:
        return None
    result = latest["result"]
    view: dict[str, Any] = {
        "idx": latest["idx"],
        "generation": latest["generation"],
        "purpose": latest["purpose"],
        "law_hash": latest["law_hash"],
        "j": result.get("j"),
        "valid": result.get("valid"),
        "mean_cp_per_tap": _finite(result.get("mean_cp_per_tap", [])),
        "duty_cycle": _finite(result["duty_cycle"]),
        "switch_count": list(result["switch_count"]),
        "lines": list(LINE_NAMES),
        "c_mu": result.get("diagnostics", {}).get("c_mu"),
        "p0_bar": result.get("diagnostics", {}).get("mean_p0_bar"),
        "taps": tap_layout(),
        "commands": None,
    }
    view["commands"] = recent_commands(reader, latest["idx"], result)
    return view


def recent_commands(reader: CampaignReader, idx: int, result: dict[str, Any]) -> dict[str, Any] | None:
    """The last stored valve commands of evaluation ``idx``, else of the latest evaluation with a trace."""
    trace = stored_trace(reader, idx, result)
    if trace is None or trace[1] is None:
        traced = reader.latest_traced()
        found = None if traced is None else reader.result(traced)
        if found is None:
            return None
        idx = found["idx"]
        trace = stored_trace(reader, idx, found["result"])
        if trace is None or trace[1] is None:
            return None
    lines = trace[1]
    recent = lines[-RECENT_COMMAND_SAMPLES:]
    offset = lines.shape[0] - recent.shape[0]
    return {
        "idx": idx,
        "t_ms": _finite((np.arange(recent.shape[0]) + offset) * 1e3 / SAMPLE_RATE_HZ, 2),
        "lines": [recent[:, e].astype(int).tolist() for e in range(N_VALVE_LINES)],
        "source": f"evaluation {idx}, {trace[2]}",
    }


def evaluation_detail(reader: CampaignReader, idx: int) -> dict[str, Any] | None:
    """One evaluation's result, its law's expression, its trace (first second) and Welch spectra."""
    from learner.report.spectra import psd

    found = reader.result(idx)
    if found is None:
        return None
    result = found["result"]
    detail: dict[str, Any] = {
        "idx": idx,
        "kind": found["kind"],
        "purpose": found["purpose"],
        "generation": found["generation"],
        "law_hash": found["law_hash"],
        "j": result.get("j"),
        "mean_cp": result.get("mean_cp"),
        "valid": result.get("valid"),
        "invalid_reasons": result.get("invalid_reasons", []),
        "duty_cycle": _finite(result["duty_cycle"]),
        "expression": reader.expression(found["law_hash"]) if found["law_hash"] else None,
        "trace": None,
        "spectra": None,
    }
    trace = stored_trace(reader, idx, result)
    if trace is None:
        return detail
    cp, commands, source = trace
    n = cp.shape[0]
    shown = min(n, SHOWN_SAMPLES)
    detail["trace"] = {
        "source": source,
        "n_samples": n,
        "t_ms": _finite(np.arange(shown) * 1e3 / SAMPLE_RATE_HZ, 2),
        "cp": {f"s{i + 1}": _finite(cp[:shown, i], 4) for i in range(cp.shape[1])},
        "commands": None
        if commands is None
        else {LINE_NAMES[e]: commands[:shown, e].astype(int).tolist() for e in range(N_VALVE_LINES)},
    }
    if n >= 16:
        spectra: dict[str, Any] = {"cp": {}}
        for i in SPECTRUM_TAPS:
            f, s = psd(cp[:, i])
            spectra["cp"][f"s{i + 1}"] = _finite(s[1:], 8)
        spectra["f_hz"] = _finite(f[1:], 3)
        if commands is not None and np.ptp(commands) > 0:
            _, s = psd(commands.mean(axis=1))
            spectra["command"] = _finite(s[1:], 8)
        detail["spectra"] = spectra
    return detail


def lateness_histogram(reader: CampaignReader, endpoint: str) -> dict[str, Any] | None:
    """Counts of tick lateness over the window of ``endpoint``'s latest evaluation with a trace file, or None.

    Per-tick lateness is only in the loop's HDF5 trace file, so this needs the file on this machine.
    """
    latest = reader.latest_with_trace_file(endpoint)
    if latest is None:
        return None
    trace_ref = latest["result"].get("trace_ref")
    if not trace_ref or not Path(trace_ref).is_file():
        return None
    import h5py

    try:
        with h5py.File(trace_ref, "r") as handle:
            if "lateness_us" not in handle:
                return None
            start = int(handle.attrs.get("window_start", 0))
            count = int(handle.attrs.get("window_samples", handle["lateness_us"].shape[0] - start))
            lateness = np.asarray(handle["lateness_us"][start : start + count], dtype=np.float64)
    except OSError:
        return None
    counts, _ = np.histogram(lateness, bins=np.asarray(LATENESS_EDGES_US))
    labels = [
        f"{LATENESS_EDGES_US[i]:g}-{LATENESS_EDGES_US[i + 1]:g}"
        if math.isfinite(LATENESS_EDGES_US[i + 1])
        else f">{LATENESS_EDGES_US[i]:g}"
        for i in range(len(LATENESS_EDGES_US) - 1)
    ]
    return {
        "idx": latest["idx"],
        "ticks": int(lateness.size),
        "labels_us": labels,
        "counts": counts.astype(int).tolist(),
        "max_us": float(lateness.max()) if lateness.size else 0.0,
        "clock": latest["result"].get("timing", {}).get("clock"),
    }
