"""The report's Pareto section: every evaluated law in (C_mu, J), the front, b* and the best law."""

from __future__ import annotations

from pathlib import Path

from learner.report.data import CampaignData
from learner.report.figures import _pyplot, _save
from learner.report.page import Section, Table
from learner.report.pareto import PAPER_B_STAR, LawPoint, law_points, pareto_front

FIGURE = "pareto.png"


def plot_pareto(
    points: list[LawPoint],
    front: list[LawPoint],
    best: LawPoint | None,
    reference: tuple[str, float, float] | None,
    path: Path,
) -> Path:
    """Scatter of (C_mu, J) for all laws, the front as a step line, the paper's b*, b* here and the best."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.5), constrained_layout=True)
    ax.scatter(
        [1e3 * p.c_mu for p in points], [p.j for p in points], s=14, color="0.6", label="evaluated laws"
    )
    ax.step(
        [1e3 * p.c_mu for p in front],
        [p.j for p in front],
        where="post",
        color="tab:blue",
        marker="o",
        markersize=5,
        label=f"Pareto front ({len(front)} laws)",
    )
    ax.scatter(
        [1e3 * PAPER_B_STAR[1]], [PAPER_B_STAR[0]], marker="*", s=220, color="black", label="b* (paper)"
    )
    if reference is not None:
        label, j, c_mu = reference
        ax.scatter([1e3 * c_mu], [j], marker="*", s=160, color="tab:orange", label=f"b* here: {label}")
    if best is not None:
        ax.scatter(
            [1e3 * best.c_mu],
            [best.j],
            marker="D",
            s=70,
            facecolors="none",
            edgecolors="tab:red",
            linewidths=2,
            label="campaign's best",
        )
    ax.set_xlabel(r"$C_\mu$ ($\times 10^{-3}$)")
    ax.set_ylabel("J (–)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return _save(fig, path)


def pareto_section(
    data: CampaignData, best_hash: str | None, reference: tuple[str, float, float] | None, out: Path
) -> Section:
    """The section, or a note saying why there is no C_mu to plot."""
    section = Section("Pareto front of J and C_mu")
    points = law_points(data)
    if not points:
        section.paragraph(
            "No evaluation carries C_mu: rig results need energy.jet_velocity_m_s (docs/campaign.md).",
            missing=True,
        )
        return section
    front = pareto_front(points)
    best = next((p for p in points if p.law_hash == best_hash), None)
    plot_pareto(points, front, best, reference, out / FIGURE)
    section.figure(
        FIGURE,
        (
            "Every evaluated law at its mean C_mu and mean J over its valid evaluations (C_mu from the "
            "simulated plant's energetics, or the jet-velocity calibration on a rig); the blue steps join "
            "the laws no other law beats in both. Black star: the paper's b* (J 0.664, C_mu 9.6e-3); "
            "orange star: the periodic reference of this campaign when known; red diamond: the best law "
            "of the last generation."
        ),
    )
    names = {h: info.simplified_expression or info.exact_expression or h for h, info in data.laws.items()}
    table = Table(["law on the front", "J", "C_mu (1e-3)", "evaluations"])
    for point in front:
        table.add(
            names.get(point.law_hash, point.law_hash),
            round(point.j, 4),
            round(1e3 * point.c_mu, 3),
            point.n_evaluations,
        )
    section.table(table)
    return section
