"""The sweep figure (paper figure OL_DC_J_Cu): J and C_mu against St_H, by duty.

matplotlib is imported inside ``plot_sweep`` only, so importing sim_plant never loads it
(the loop process must stay free of it).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

from sim_plant.sweep import SweepRow, best_row

MAX_LEGEND_DUTIES = 8


def plot_sweep(rows: Sequence[SweepRow], path: str | Path, title: str | None = None) -> None:
    """Two panels, J (a) and C_mu (b) against St_H (log axis), one series per duty; PNG at ``path``.

    As in the paper, lines join the cases with duty <= 40 % (one line per duty); cases
    above 40 % are markers only. Error bars are seed-to-seed standard deviations; the
    red ring marks the best case.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from matplotlib.ticker import NullFormatter

    groups: dict[int, list[SweepRow]] = defaultdict(list)
    for row in rows:
        groups[round(100 * row.case.duty)].append(row)
    duties = sorted(groups)
    many = len(duties) > MAX_LEGEND_DUTIES
    cmap = plt.get_cmap("viridis")
    markers = "osD^vP*Xh"
    fig, (ax_j, ax_c) = plt.subplots(1, 2, figsize=(12, 5.2), constrained_layout=True)
    for index, duty in enumerate(duties):
        series = sorted(groups[duty], key=lambda r: r.st_h)
        colour = cmap(0.9 * index / max(len(duties) - 1, 1))
        joined = duty <= 40
        style = {
            "color": colour,
            "marker": "." if many else markers[index % len(markers)],
            "markersize": 3 if many else 6,
            "linestyle": "-" if joined else "none",
            "linewidth": 0.6 if many else 1.2,
            "capsize": 0 if many else 2,
            "label": None if many else f"DC {duty} %" + ("" if joined else " (not joined)"),
        }
        st = [r.st_h for r in series]
        ax_j.errorbar(st, [r.j_mean for r in series], yerr=[r.j_std for r in series], **style)
        ax_c.errorbar(
            st, [1e3 * r.c_mu_mean for r in series], yerr=[1e3 * r.c_mu_std for r in series], **style
        )
    best = best_row(rows)
    lo = min(r.st_h for r in rows)
    hi = max(r.st_h for r in rows)
    ring = {
        "marker": "o",
        "markersize": 13,
        "markerfacecolor": "none",
        "markeredgecolor": "red",
        "markeredgewidth": 2,
        "linestyle": "none",
        "zorder": 5,
    }
    ax_j.plot(
        [best.st_h],
        [best.j_mean],
        label=f"best: St_H {best.st_h:.2f}, DC {100 * best.case.duty:.0f} %, J = {best.j_mean:.3f}",
        **ring,
    )
    ax_c.plot([best.st_h], [1e3 * best.c_mu_mean], **ring)
    ax_j.axhline(1.0, color="grey", linestyle=":", linewidth=1)
    for ax, label, tag in (
        (ax_j, "J (mean Cp forced / unforced)", "(a)"),
        (ax_c, r"$C_\mu$ ($\times 10^{-3}$)", "(b)"),
    ):
        ax.set_xscale("log")
        ticks = [t for t in (0.1, 0.2, 0.5, 1, 2, 5, 10, 20) if lo / 1.5 <= t <= hi * 1.5]
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(r"$St_H = f H / U_\infty$")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(tag, loc="left")
    if many:
        scalar = plt.cm.ScalarMappable(cmap=cmap, norm=Normalize(min(duties), max(duties)))
        fig.colorbar(scalar, ax=ax_c, label="duty cycle (%)")
    ax_j.legend(fontsize=8, loc="upper right")
    seeds = len(rows[0].j) if rows else 0
    fig.suptitle(title or f"Periodic forcing on the simulated plant ({seeds} seeds per case)")
    fig.savefig(path, dpi=130)
    plt.close(fig)
