"""The report's PNG figures (matplotlib, Agg backend, imported on first use).

Every frequency axis is St_H = f H / U_inf, with the frequency in Hz on a secondary axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learner.report.analysis import BestLaw, LawMap, Learning, Reference, SensorResponse
from learner.report.mds import voronoi_cells
from learner.report.sweep import SweepCase, best_case
from protocol.constants import BODY_HEIGHT_M, SAMPLE_RATE_HZ, U_INF_M_S, strouhal

DPI = 110
ST_LABEL = r"$St_H = f\,H/U_\infty$  (–)"
NYQUIST_ST = strouhal(SAMPLE_RATE_HZ / 2)
PURPOSE_ORDER = ("baseline", "baseline_rerun", "first", "rerun", "reevaluation")


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "legend.fontsize": 8})
    return plt


def _hz_axis(ax: Any) -> None:
    """A secondary x axis in Hz above an St_H axis."""
    secondary = ax.secondary_xaxis(
        "top", functions=(lambda st: st * U_INF_M_S / BODY_HEIGHT_M, lambda f: f * BODY_HEIGHT_M / U_INF_M_S)
    )
    secondary.set_xlabel("f (Hz)")
    secondary.xaxis.set_major_formatter(lambda t, _: f"{t:g}")


def _log_ticks(ax: Any, values: Any) -> None:
    """Plain-number ticks on a log J axis (matplotlib would label a 0.6..1.4 range 6x10^-1 only)."""
    from matplotlib.ticker import FixedLocator, MaxNLocator, NullFormatter, NullLocator

    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size == 0:
        return
    lo, hi = float(v.min()), float(v.max())
    if hi <= lo:
        lo, hi = 0.9 * lo, 1.1 * hi
    ticks = [t for t in MaxNLocator(nbins=8).tick_values(lo, hi) if t > 0]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(lambda t, _: f"{t:.3g}")
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_ylim(lo / 1.04, hi * 1.04)


def _st_log_ticks(ax: Any, low: float = 0.05, high: float = 20.0) -> None:
    """Plain-number St_H ticks (0.1, 0.2, 0.5, 1, ...) on a log frequency axis."""
    from matplotlib.ticker import FixedLocator, NullFormatter

    ticks = [t for t in (0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 20) if low <= t <= high]
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_major_formatter(lambda t, _: f"{t:g}")
    ax.xaxis.set_minor_formatter(NullFormatter())


def _legend_below(ax: Any, ncol: int = 2) -> None:
    """A legend under the axes, so that it never hides data."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=ncol)


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _generation_colours(generations: Sequence[int]) -> dict[int, Any]:
    plt = _pyplot()
    cmap = plt.get_cmap("viridis")
    n = max(len(generations) - 1, 1)
    return {g: cmap(0.85 * i / n) for i, g in enumerate(generations)}


def plot_learning(learn: Learning, path: Path, reference_j: float | None = None) -> Path:
    """(a) J by rank per generation, (b) best J per generation and its spread, (c) evaluations, rig time."""
    plt = _pyplot()
    fig, (ax_a, ax_b, ax_c) = plt.subplots(1, 3, figsize=(16, 5), constrained_layout=True)
    colours = _generation_colours([g.generation for g in learn.generations])
    for g in learn.generations:
        if g.costs.size == 0:
            continue
        note = f", {g.n_penalized} penalised not shown" if g.n_penalized else ""
        ax_a.plot(
            g.ranks,
            g.costs,
            marker="o",
            markersize=3,
            linewidth=1,
            color=colours[g.generation],
            label=f"n = {g.generation}{note}",
        )
    ax_a.set_yscale("log")
    _log_ticks(ax_a, np.concatenate([g.costs for g in learn.generations] or [np.zeros(0)]))
    ax_a.set_xlabel("rank m of the individual in its generation (–)")
    ax_a.set_ylabel("J (mean base Cp forced / unforced, log scale)")
    ax_a.set_title("(a) J of every individual", loc="left")
    ax_a.grid(True, which="both", alpha=0.3)
    if learn.generations:
        _legend_below(ax_a)
    shown = [g for g in learn.generations if g.best_cost is not None]
    ax_b.errorbar(
        [g.generation for g in shown],
        [g.best_cost for g in shown],
        yerr=[g.best_std or 0.0 for g in shown],
        marker="o",
        capsize=4,
        color="black",
        label="best individual (mean ± std of its evaluations)",
    )
    for g in shown:
        ax_b.annotate(
            f"{g.best_n}",
            (g.generation, g.best_cost),
            textcoords="offset points",
            xytext=(6, 4),
            fontsize=7,
            color="grey",
        )
    if reference_j is not None:
        ax_b.axhline(
            reference_j,
            color="red",
            linestyle="--",
            linewidth=1,
            label=f"J* periodic reference = {reference_j:.3f}",
        )
    ax_b.set_xlabel("generation n (–)")
    ax_b.set_ylabel("J of the best individual (–)")
    ax_b.set_title("(b) best J per generation (grey: its evaluations)", loc="left")
    ax_b.set_xticks([g.generation for g in learn.generations])
    ax_b.grid(True, alpha=0.3)
    _legend_below(ax_b)
    gens = list(learn.evaluations_by_generation)
    bottom = np.zeros(len(gens))
    purposes = sorted(
        {p for c in learn.evaluations_by_generation.values() for p in c},
        key=lambda p: (PURPOSE_ORDER.index(p) if p in PURPOSE_ORDER else 99, p),
    )
    cmap = plt.get_cmap("tab10")
    for i, purpose in enumerate(purposes):
        heights = np.array([learn.evaluations_by_generation[g].get(purpose, 0) for g in gens], dtype=float)
        ax_c.bar(gens, heights, bottom=bottom, color=cmap(i), label=purpose, width=0.7)
        bottom += heights
    ax_c.set_xlabel("generation n (0: initial baseline) (–)")
    ax_c.set_ylabel("evaluations (count)")
    ax_c.set_xticks(gens)
    ax_c.set_title(
        f"(c) {learn.total_evaluations} evaluations, {learn.total_rig_time_s / 60:.1f} min of rig time",
        loc="left",
    )
    twin = ax_c.twinx()
    cumulative = np.cumsum([learn.rig_time_by_generation.get(g, 0.0) for g in gens]) / 60.0
    twin.plot(gens, cumulative, color="black", marker="s", markersize=4, label="rig time, cumulative")
    twin.set_ylabel("cumulative rig time: rest + settle + window (min)")
    twin.set_ylim(bottom=0)
    handles, labels = ax_c.get_legend_handles_labels()
    more_h, more_l = twin.get_legend_handles_labels()
    ax_c.legend(handles + more_h, labels + more_l, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    return _save(fig, path)


def plot_best_laws(best: Sequence[BestLaw], ref: Reference | None, path: Path) -> Path:
    """Per distinct actuation (one row each): (a) PSD of its command beside b*'s, (b) one period of it."""
    plt = _pyplot()
    rows = max(len(best), 1)
    edges = max((law.period_lines.shape[1] for law in best), default=1)
    fig, axes = plt.subplots(
        rows,
        2,
        figsize=(15, (1.9 if edges == 1 else 2.6) * rows + 1.6),
        constrained_layout=True,
        squeeze=False,
        gridspec_kw={"width_ratios": [2.2, 1]},
        sharex="col",
    )
    cmap = plt.get_cmap("tab10")
    for i, law in enumerate(best):
        ax_a, ax_b = axes[i]
        if ref is not None and ref.spectrum is not None and ref.frequency_hz is not None:
            ax_a.plot(
                strouhal(1.0) * ref.frequency_hz[1:],
                ref.spectrum[1:],
                color="0.55",
                linestyle="--",
                linewidth=0.9,
                label=f"{ref.label}, J* = {ref.j:.3f}",
            )
        ax_a.plot(
            strouhal(1.0) * law.frequency_hz[1:],
            law.spectrum[1:],
            color=cmap(i),
            linewidth=1.1,
            label=f"{law.label}: J = {law.cost:.3f}, dominant St_H {_st(law.dominant_hz)}, "
            f"DC {100 * law.duty:.1f} %",
        )
        ax_a.set_yscale("log")
        ax_a.set_ylim(float(np.max(law.spectrum)) * 1e-6, float(np.max(law.spectrum)) * 20)
        ax_a.set_xlim(0, NYQUIST_ST)
        ax_a.set_ylabel(r"$S_b$ (1/Hz)")
        ax_a.grid(True, which="major", alpha=0.3)
        ax_a.legend(loc="upper right")
        _plot_period(ax_b, law.period_lines, cmap(i))
        period_ms = 1e3 * law.period_samples / SAMPLE_RATE_HZ
        head = (
            ("(b) one period of each command" + ("" if edges == 1 else ", edges stacked") + "\n")
            if i == 0
            else ""
        )
        ax_b.set_title(
            f"{head}{law.label}: T = {period_ms:.1f} ms ({law.period_samples} samples)",
            loc="left",
            fontsize=9 if i else 11,
        )
        ax_b.grid(True, axis="x", alpha=0.3)
    if best:
        _hz_axis(axes[0][0])
        axes[0][0].set_title("(a) power spectral density of the command", loc="left")
        axes[-1][0].set_xlabel(ST_LABEL)
        axes[-1][1].set_xlabel("phase t / T from a rising edge (–)")
    return _save(fig, path)


EDGE_NAMES = ("top", "bottom", "left", "right")


def _plot_period(ax: Any, lines: Any, colour: Any) -> None:
    """One period of the command (one line per driven edge, stacked) against the phase t / T."""
    period, n_lines = lines.shape
    phase = np.arange(period + 1) / period
    ticks, names = [], []
    for e in range(n_lines):
        offset = 1.5 * (n_lines - 1 - e)
        u = np.append(lines[:, e], lines[-1, e]) + offset
        ax.step(phase, u, where="post", color=colour, linewidth=1.4)
        ax.fill_between(phase, u, offset, step="post", color=colour, alpha=0.25)
        if n_lines == 1:
            ticks += [offset, offset + 1]
            names += ["OFF", "ON"]
        else:
            ticks.append(offset + 0.5)
            names.append(EDGE_NAMES[e])
    ax.set_ylim(-0.1, 1.5 * (n_lines - 1) + 1.25)
    ax.set_yticks(ticks, names)
    ax.set_xlim(0, 1)


def _st(frequency_hz: float | None) -> str:
    return "–" if frequency_hz is None else f"{strouhal(frequency_hz):.2f}"


def plot_inputs(
    inputs: Sequence[str],
    shares: dict[int, dict[str, float]],
    costs: dict[int, dict[str, list[float]]],
    path: Path,
) -> Path:
    """(a) share of individuals whose effective law reads each input, per generation; (b) their J."""
    plt = _pyplot()
    width_in = max(10.0, 0.55 * len(inputs) + 4)
    fig, (ax_a, ax_b) = plt.subplots(2, 1, figsize=(width_in, 8.5), constrained_layout=True, sharex=True)
    generations = sorted(shares)
    colours = _generation_colours(generations)
    x = np.arange(len(inputs))
    bar = 0.8 / max(len(generations), 1)
    for i, g in enumerate(generations):
        offset = (i - (len(generations) - 1) / 2) * bar
        ax_a.bar(
            x + offset,
            [100 * shares[g][name] for name in inputs],
            width=bar,
            color=colours[g],
            label=f"n = {g}",
        )
        for k, name in enumerate(inputs):
            js = costs.get(g, {}).get(name, [])
            if js:
                ax_b.scatter(np.full(len(js), x[k] + offset), js, s=12, color=colours[g], alpha=0.8)
    ax_a.set_ylabel("individuals reading the input (%)")
    ax_a.set_title("(a) share of the individuals whose effective law reads each input", loc="left")
    handles, labels = ax_a.get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        loc="outside upper center",
        ncol=min(len(generations), 10),
        title="generation (colours as in both panels)",
    )
    ax_a.grid(True, axis="y", alpha=0.3)
    ax_b.set_yscale("log")
    _log_ticks(ax_b, [j for c in costs.values() for v in c.values() for j in v])
    ax_b.set_ylabel("J of the individual (log scale)")
    ax_b.set_title("(b) J of the evaluated individuals that read each input", loc="left")
    ax_b.grid(True, which="both", axis="y", alpha=0.3)
    ax_b.set_xticks(x, list(inputs), rotation=45 if len(inputs) > 12 else 0)
    ax_b.set_xlabel("input of the law (–)")
    return _save(fig, path)


def _map_bounds(points: Any) -> tuple[float, float, float, float]:
    """Axes limits around the points, padded so that neither side is under 0.6 of the other (equal aspect)."""
    low, high = points.min(axis=0), points.max(axis=0)
    span = np.maximum(high - low, 1e-12)
    side = np.maximum(span, 0.6 * span.max()) * 1.16
    centre = 0.5 * (low + high)
    return (
        centre[0] - side[0] / 2,
        centre[0] + side[0] / 2,
        centre[1] - side[1] / 2,
        centre[1] + side[1] / 2,
    )


def _label_spots(centroids: Any, points: Any, bounds: tuple[float, float, float, float]) -> list[Any]:
    """Where to write each cluster's number: inside its Voronoi cell, as far as possible from every point."""
    xmin, xmax, ymin, ymax = bounds
    span = np.array([xmax - xmin, ymax - ymin])
    span = np.where(span > 0, span, 1.0)
    gx, gy = np.meshgrid(np.linspace(xmin, xmax, 80)[3:-3], np.linspace(ymin, ymax, 80)[3:-3])
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    owner = np.argmin(np.sum(((grid[:, None, :] - centroids[None, :, :]) / span) ** 2, axis=2), axis=1)
    clearance = np.min(np.sum(((grid[:, None, :] - points[None, :, :]) / span) ** 2, axis=2), axis=1)
    to_centre = np.sum(((grid - centroids[owner]) / span) ** 2, axis=1)
    spots = []
    for k, centre in enumerate(centroids):
        mine = owner == k
        if not mine.any():
            spots.append(centre)
            continue
        score = np.minimum(clearance[mine], 0.004) - 0.05 * to_centre[mine]
        spots.append(grid[mine][int(np.argmax(score))])
    return spots


def plot_map(law_map: LawMap, path: Path) -> Path:
    """Classical MDS of the laws with k-means clusters (Voronoi cells), points coloured by percentile rank."""
    plt = _pyplot()
    from matplotlib.patches import Polygon

    fig, ax = plt.subplots(figsize=(9, 7.5), constrained_layout=True)
    p = law_map.coordinates
    bounds = _map_bounds(p)
    for cell in voronoi_cells(law_map.clusters.centroids, bounds):
        ax.add_patch(Polygon(cell, closed=True, fill=False, edgecolor="0.35", linewidth=1.0, zorder=1))
    order = np.argsort(law_map.percentile)
    scatter = ax.scatter(
        p[order, 0],
        p[order, 1],
        c=law_map.percentile[order],
        cmap="jet",
        vmin=0,
        vmax=100,
        s=28,
        edgecolors="black",
        linewidths=0.3,
        zorder=3,
    )
    best = law_map.best_point
    ax.scatter(
        [p[best, 0]],
        [p[best, 1]],
        marker="*",
        s=260,
        facecolor="none",
        edgecolors="black",
        linewidths=1.2,
        zorder=4,
        label=f"best individual, J = {law_map.costs[best]:.3f}",
    )
    for k, spot in enumerate(_label_spots(law_map.clusters.centroids, p, bounds)):
        ax.text(
            spot[0],
            spot[1],
            str(k + 1),
            ha="center",
            va="center",
            fontsize=11,
            zorder=5,
            bbox={"boxstyle": "square,pad=0.25", "facecolor": "white", "edgecolor": "black"},
        )
    ax.set_xlim(bounds[0], bounds[1])
    ax.set_ylim(bounds[2], bounds[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(r"$\gamma_1$ (CMDS coordinate of D, –)")
    ax.set_ylabel(r"$\gamma_2$ (CMDS coordinate of D, –)")
    ax.set_title(
        f"{p.shape[0]} individuals ({law_map.n_distinct_laws} distinct laws), "
        f"alpha = {law_map.alpha:.3g}, 2-D quality {100 * law_map.quality:.0f} %; "
        "clusters numbered by mean J",
        fontsize=10,
    )
    fig.colorbar(scatter, ax=ax, label="percentile rank by J (%)", shrink=0.85)
    ax.legend(loc="best")
    return _save(fig, path)


ENERGY_PANELS = (
    ("j", "J (–)", 1.0),
    ("c_mu", r"$C_\mu$ ($\times 10^{-3}$)", 1e3),
    ("drag_change_percent", r"drag change $C_D^f/C_D^u - 1$ (%)", 1.0),
    ("actuation_efficiency", r"$A_e$ (–)", 1.0),
    ("power_saving", r"$P_s$ (–)", 1.0),
)


def drag_change_percent(energetics: dict[str, float]) -> float | None:
    """Relative drag change C_D^f / C_D^u - 1 in percent (negative: drag reduced)."""
    if "delta_drag_coefficient" in energetics and energetics.get("drag_coefficient_unforced"):
        return -100.0 * energetics["delta_drag_coefficient"] / energetics["drag_coefficient_unforced"]
    return None


def plot_energetics(rows: Sequence[tuple[str, dict[str, float]]], path: Path) -> Path:
    """Bars of J, C_mu, drag change, A_e and P_s (paper eq. 4.1) per law."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(ENERGY_PANELS), figsize=(16, 4.2), constrained_layout=True)
    cmap = plt.get_cmap("tab10")
    names = [name for name, _ in rows]
    colours = ["black" if name.startswith("b*") else cmap(i) for i, name in enumerate(names)]
    short = [name.split(" ")[0] for name in names]
    for ax, (key, label, scale) in zip(axes, ENERGY_PANELS, strict=True):
        values = []
        for _, energy in rows:
            value = drag_change_percent(energy) if key == "drag_change_percent" else energy.get(key)
            values.append(np.nan if value is None else scale * value)
        ax.bar(short, values, color=colours)
        for i, v in enumerate(values):
            if np.isfinite(v):
                ax.annotate(f"{v:.3g}", (i, v), ha="center", va="bottom" if v >= 0 else "top", fontsize=8)
        ax.set_title(label)
        ax.axhline(0.0, color="grey", linewidth=0.8)
        ax.margins(y=0.15)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].set_ylabel("value per law (units in each title)")
    return _save(fig, path)


def plot_sensor_spectra(response: SensorResponse, path: Path, forced_label: str) -> Path:
    """Welch spectra of s1..s4 on the symmetry line, unforced and with the best law."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5), constrained_layout=True, sharex=True, sharey=True)
    for k, ax in enumerate(axes.flat[: len(response.forced)]):
        sensor = response.sensors[k]
        ax.loglog(
            strouhal(1.0) * response.unforced_frequency_hz[1:],
            response.unforced[k][1:],
            color="0.4",
            linewidth=1,
            label=f"unforced (baseline, evaluation {response.baseline_idx})",
        )
        ax.loglog(
            strouhal(1.0) * response.frequency_hz[1:],
            response.forced[k][1:],
            color="tab:blue",
            linewidth=1,
            label=forced_label,
        )
        if response.dominant_hz:
            ax.axvline(
                strouhal(response.dominant_hz),
                color="red",
                linestyle="--",
                linewidth=1,
                label=f"dominant forcing St_H {strouhal(response.dominant_hz):.2f}",
            )
        ax.set_title(f"s{sensor + 1} (symmetry line y = 0)", loc="left")
        ax.grid(True, which="major", alpha=0.3)
        ax.set_xlim(0.05, NYQUIST_ST)
        _st_log_ticks(ax)
        _hz_axis(ax)
    for ax in axes[1]:
        ax.set_xlabel(ST_LABEL)
    for ax in axes[:, 0]:
        ax.set_ylabel(r"PSD of $C_p$ (1/Hz)")
    axes.flat[0].legend(loc="lower left")
    return _save(fig, path)


def plot_coherence(response: SensorResponse, path: Path) -> Path:
    """Amplitude of the spectral coherence between the best law's command and s1..s4."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), constrained_layout=True, sharex=True, sharey=True)
    st = strouhal(1.0) * response.coherence_frequency_hz
    for k, ax in enumerate(axes.flat[: len(response.coherence)]):
        sensor = response.sensors[k]
        ax.plot(st, response.coherence[k], color="tab:blue", linewidth=1)
        if response.dominant_hz:
            ax.axvline(
                strouhal(response.dominant_hz),
                color="red",
                linestyle="--",
                linewidth=1,
                label=f"dominant forcing St_H {strouhal(response.dominant_hz):.2f}",
            )
            ax.legend(loc="upper right")
        ax.set_title(f"command {response.label} and s{sensor + 1}", loc="left")
        ax.set_ylim(0, 1.05)
        ax.set_xlim(0, NYQUIST_ST)
        ax.grid(True, alpha=0.3)
        _hz_axis(ax)
    for ax in axes[1]:
        ax.set_xlabel(ST_LABEL)
    for ax in axes[:, 0]:
        ax.set_ylabel(r"coherence amplitude $|\Psi_{b,C_{p_i}}|$ (–)")
    return _save(fig, path)


def plot_sweep(cases: Sequence[SweepCase], path: Path) -> Path:
    """J (a) and C_mu (b) against St_H by duty; lines join the duties <= 40 % (paper figure OL_DC_J_Cu)."""
    plt = _pyplot()
    groups: dict[int, list[SweepCase]] = {}
    for case in cases:
        groups.setdefault(round(100 * case.duty), []).append(case)
    duties = sorted(groups)
    cmap = plt.get_cmap("viridis")
    markers = "osD^vP*Xh"
    many = len(duties) > len(markers)
    fig, (ax_j, ax_c) = plt.subplots(1, 2, figsize=(14, 5.5), constrained_layout=True)
    for i, duty in enumerate(duties):
        series = sorted(groups[duty], key=lambda c: c.st_h)
        joined = duty <= 40
        style = {
            "color": cmap(0.9 * i / max(len(duties) - 1, 1)),
            "marker": "." if many else markers[i],
            "linestyle": "-" if joined else "none",
            "capsize": 0 if many else 2,
            "linewidth": 1.1,
            "label": None if many else f"DC {duty} %" + ("" if joined else " (not joined)"),
        }
        st = [c.st_h for c in series]
        ax_j.errorbar(st, [c.j_mean for c in series], yerr=[c.j_std for c in series], **style)
        ax_c.errorbar(
            st, [1e3 * c.c_mu_mean for c in series], yerr=[1e3 * c.c_mu_std for c in series], **style
        )
    best = best_case(list(cases))
    ring = {
        "marker": "o",
        "markersize": 13,
        "markerfacecolor": "none",
        "markeredgecolor": "red",
        "markeredgewidth": 2,
        "linestyle": "none",
        "zorder": 5,
    }
    ax_j.plot([best.st_h], [best.j_mean], label=f"best: {best.label}, J* = {best.j_mean:.3f}", **ring)
    ax_c.plot([best.st_h], [1e3 * best.c_mu_mean], **ring)
    ax_j.axhline(1.0, color="grey", linestyle=":", linewidth=1)
    for ax, label, tag in (
        (ax_j, "J (mean base Cp forced / unforced) (–)", "(a)"),
        (ax_c, r"$C_\mu$ ($\times 10^{-3}$)", "(b)"),
    ):
        ax.set_xscale("log")
        _st_log_ticks(ax, 0.1, 20.0)
        ax.set_xlabel(ST_LABEL)
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(tag, loc="left")
    if many:
        scalar = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(min(duties), max(duties)))
        fig.colorbar(scalar, ax=ax_c, label="duty cycle (%)")
    ax_j.legend(loc="upper right")
    return _save(fig, path)


__all__ = [
    "drag_change_percent",
    "plot_best_laws",
    "plot_coherence",
    "plot_energetics",
    "plot_inputs",
    "plot_learning",
    "plot_map",
    "plot_sensor_spectra",
    "plot_sweep",
]
