"""The map of the laws (paper section 3.5 and appendix A): distance, classical MDS, k-means, percentile rank.

D_lm^2 = <|b^l(s) - b^m(s)|^2>_{l,m} + alpha |J_l - J_m|, the average taken over the short
sensor traces of both laws (each law's commands regenerated on each trace), alpha the
ratio of the largest command term to the largest cost difference.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from learner.report.commands import CommandGenerator, comparison_start, driven_lines
from learner.report.data import Trace
from protocol.law import LawSpec

DEFAULT_CLUSTERS = 5
"""The paper distinguishes five clusters."""
KMEANS_SEED = 0


@dataclass(frozen=True)
class Scaling:
    """CMDS of a distance matrix: coordinates (N x r), eigenvalues (descending), quality of r dimensions."""

    coordinates: NDArray[np.float64]
    eigenvalues: NDArray[np.float64]

    @property
    def quality(self) -> float:
        """sum of the r used eigenvalues / sum of the positive ones (appendix A)."""
        positive = self.eigenvalues[self.eigenvalues > 0]
        if positive.size == 0:
            return 0.0
        used = self.eigenvalues[: self.coordinates.shape[1]]
        return float(np.clip(used, 0.0, None).sum() / positive.sum())


def classical_mds(distances: NDArray[np.floating], dimensions: int = 2) -> Scaling:
    """Centred points whose pairwise distances approximate ``distances`` (exact for Euclidean input)."""
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise ValueError(f"a distance matrix is square; got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError("the distance matrix holds non-finite values")
    if not np.allclose(d, d.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(d).max(initial=0.0)))):
        raise ValueError("the distance matrix is not symmetric")
    if dimensions < 1:
        raise ValueError(f"dimensions = {dimensions}; give at least 1")
    n = d.shape[0]
    centring = np.eye(n) - np.full((n, n), 1.0 / n)
    gram = centring @ (-0.5 * d**2) @ centring
    gram = 0.5 * (gram + gram.T)
    values, vectors = np.linalg.eigh(gram)
    order = np.argsort(values)[::-1]
    values, vectors = values[order], vectors[:, order]
    r = min(dimensions, n)
    scale = np.sqrt(np.clip(values[:r], 0.0, None))
    coordinates = vectors[:, :r] * scale
    if coordinates.shape[1] < dimensions:
        coordinates = np.hstack([coordinates, np.zeros((n, dimensions - coordinates.shape[1]))])
    return Scaling(coordinates=coordinates, eigenvalues=values)


def pairwise_distances(points: NDArray[np.floating]) -> NDArray[np.float64]:
    """Euclidean distances between the rows of ``points``."""
    p = np.asarray(points, dtype=np.float64)
    diff = p[:, None, :] - p[None, :, :]
    return np.asarray(np.sqrt(np.sum(diff**2, axis=-1)), dtype=np.float64)


def command_term(
    laws: Sequence[LawSpec],
    traces: Sequence[Trace],
    harmonic_only: Sequence[bool],
    generator: CommandGenerator | None = None,
) -> NDArray[np.float64]:
    """<|b^l - b^m|^2>_{l,m} for laws l, m, law l's own sensor trace being ``traces[l]``.

    On the trace of l, every law's commands are regenerated; the term is the mean over
    the two traces (and the driven lines) of the squared command difference. Laws of
    harmonics only do not read the trace, so their commands are computed once per length.
    """
    if not len(laws) == len(traces) == len(harmonic_only):
        raise ValueError("give one trace and one harmonic-only flag per law")
    gen = generator if generator is not None else CommandGenerator()
    n = len(laws)
    lines = [driven_lines(law.n_outputs) for law in laws]
    if len(set(lines)) > 1:
        raise ValueError("laws of one map must drive the same number of lines")
    width = lines[0] if lines else 1
    open_loop: dict[tuple[int, int, int], NDArray[np.float32]] = {}
    own = np.zeros((n, n), dtype=np.float64)
    for a, trace in enumerate(traces):
        start = comparison_start(trace.n_samples)
        block = np.empty((n, trace.n_samples - start, width), dtype=np.float32)
        for m, law in enumerate(laws):
            key = (m, trace.k0, trace.n_samples)
            if harmonic_only[m] and key in open_loop:
                block[m] = open_loop[key]
                continue
            u = gen.lines(law, trace.cp, trace.k0)[start:, :width].astype(np.float32)
            if harmonic_only[m]:
                open_loop[key] = u
            block[m] = u
        flat = block.reshape(n, -1)
        own[a] = np.mean((flat - flat[a]) ** 2, axis=1)
    return 0.5 * (own + own.T)


def penalty_coefficient(command: NDArray[np.floating], costs: NDArray[np.floating]) -> float:
    """alpha = max command term / max |J_l - J_m| (0 when every J is equal)."""
    j = np.asarray(costs, dtype=np.float64)
    spread = float(j.max() - j.min()) if j.size else 0.0
    if spread <= 0.0:
        return 0.0
    return float(np.max(command)) / spread


def squared_distances(
    command: NDArray[np.floating], costs: NDArray[np.floating], alpha: float
) -> NDArray[np.float64]:
    """D^2 = command term + alpha |J_l - J_m| (paper eq. 3.5)."""
    j = np.asarray(costs, dtype=np.float64)
    return np.asarray(command, dtype=np.float64) + alpha * np.abs(j[:, None] - j[None, :])


def percentile_rank(costs: NDArray[np.floating]) -> NDArray[np.float64]:
    """Percent of the ensemble each law performs equal to or better than (lower J is better)."""
    j = np.asarray(costs, dtype=np.float64)
    if j.size == 0:
        return np.zeros(0)
    return np.asarray(100.0 * np.sum(j[None, :] >= j[:, None], axis=1) / j.size, dtype=np.float64)


@dataclass(frozen=True)
class Clusters:
    """k-means of the map: label per point (0 = lowest mean J), centroids in that order."""

    labels: NDArray[np.int64]
    centroids: NDArray[np.float64]
    mean_cost: NDArray[np.float64]


def cluster(points: NDArray[np.floating], costs: NDArray[np.floating], k: int = DEFAULT_CLUSTERS) -> Clusters:
    """k-means (scikit-learn, fixed seed) with clusters renumbered by increasing mean J, as in the paper."""
    from sklearn.cluster import KMeans

    p = np.asarray(points, dtype=np.float64)
    j = np.asarray(costs, dtype=np.float64)
    distinct = np.unique(np.round(p, 12), axis=0).shape[0]
    clusters = max(1, min(k, distinct))
    model = KMeans(n_clusters=clusters, random_state=KMEANS_SEED, n_init=10).fit(p)
    raw = np.asarray(model.labels_, dtype=np.int64)
    means = np.array([j[raw == c].mean() for c in range(clusters)])
    order = np.argsort(means, kind="stable")
    relabel = np.empty(clusters, dtype=np.int64)
    relabel[order] = np.arange(clusters)
    return Clusters(
        labels=relabel[raw], centroids=np.asarray(model.cluster_centers_)[order], mean_cost=means[order]
    )


def voronoi_cells(
    centroids: NDArray[np.floating], bounds: tuple[float, float, float, float]
) -> list[NDArray[np.float64]]:
    """Voronoi cell (polygon vertices) of each centroid; far mirror points keep every cell finite.

    ``bounds`` = (xmin, xmax, ymin, ymax) of the axes; the figure clips the cells to them.
    """
    from scipy.spatial import Voronoi

    c = np.asarray(centroids, dtype=np.float64)
    if c.shape[0] < 2:
        xmin, xmax, ymin, ymax = bounds
        return [np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])] * c.shape[0]
    xmin, xmax, ymin, ymax = bounds
    span = max(xmax - xmin, ymax - ymin, 1e-12)
    cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
    far = 10.0 * span
    guards = np.array(
        [[cx - far, cy - far], [cx + far, cy - far], [cx + far, cy + far], [cx - far, cy + far]]
    )
    diagram = Voronoi(np.vstack([c, guards]), qhull_options="Qbb Qc Qz")
    cells = []
    for point in range(c.shape[0]):
        region = diagram.regions[diagram.point_region[point]]
        vertices = diagram.vertices[[v for v in region if v >= 0]]
        centre = vertices.mean(axis=0)
        angles = np.arctan2(vertices[:, 1] - centre[1], vertices[:, 0] - centre[0])
        cells.append(vertices[np.argsort(angles)])
    return cells
