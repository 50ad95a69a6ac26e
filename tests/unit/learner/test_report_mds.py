"""The map of the laws: classical MDS, the paper's distance, alpha, percentile rank, k-means, Voronoi."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as PolygonPath

from learner.report.commands import WARMUP_SAMPLES
from learner.report.data import Trace
from learner.report.mds import (
    classical_mds,
    cluster,
    command_term,
    pairwise_distances,
    penalty_coefficient,
    percentile_rank,
    squared_distances,
    voronoi_cells,
)
from protocol.law import OPCODE, LawSpec

HARMONICS = [f"h{j}" for j in range(1, 10)]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


def test___random_points_in_a_plane___scaling_reproduces_their_distances(rng: np.random.Generator) -> None:
    points = rng.uniform(-3.0, 3.0, size=(40, 2))
    distances = pairwise_distances(points)
    scaling = classical_mds(distances, 2)
    np.testing.assert_allclose(pairwise_distances(scaling.coordinates), distances, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(scaling.coordinates.mean(axis=0), 0.0, atol=1e-12)
    assert scaling.quality == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=3, max_value=30), st.integers(min_value=0, max_value=2**32 - 1))
def test___any_planar_configuration___is_recovered_exactly(n: int, seed: int) -> None:
    points = np.random.default_rng(seed).normal(size=(n, 2)) * 5.0
    distances = pairwise_distances(points)
    recovered = pairwise_distances(classical_mds(distances, 2).coordinates)
    np.testing.assert_allclose(recovered, distances, rtol=0.0, atol=1e-9)


def test___points_in_three_dimensions___two_dimensions_are_an_approximation(rng: np.random.Generator) -> None:
    points = rng.normal(size=(30, 3)) * np.array([3.0, 2.0, 1.0])
    scaling = classical_mds(pairwise_distances(points), 2)
    assert 0.5 < scaling.quality < 1.0
    np.testing.assert_allclose(
        pairwise_distances(classical_mds(pairwise_distances(points), 3).coordinates),
        pairwise_distances(points),
        atol=1e-9,
    )


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        (np.zeros((3, 2)), "square"),
        (np.array([[0.0, 1.0], [2.0, 0.0]]), "symmetric"),
        (np.array([[0.0, np.nan], [np.nan, 0.0]]), "non-finite"),
    ],
)
def test___bad_distance_matrix___is_rejected_with_the_reason(matrix: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        classical_mds(matrix)


def test___percentile_rank___is_the_share_each_law_equals_or_beats() -> None:
    np.testing.assert_allclose(percentile_rank(np.array([0.7, 0.9, 0.7, 1.1])), [100.0, 50.0, 100.0, 25.0])
    np.testing.assert_allclose(percentile_rank(np.array([0.5, 0.6, 0.8, 0.9, 1.0])), [100, 80, 60, 40, 20])


def test___alpha___is_the_ratio_of_the_largest_command_and_cost_differences() -> None:
    command = np.array([[0.0, 0.4, 0.2], [0.4, 0.0, 0.1], [0.2, 0.1, 0.0]])
    costs = np.array([0.7, 0.8, 0.9])
    alpha = penalty_coefficient(command, costs)
    assert alpha == pytest.approx(0.4 / 0.2)
    d2 = squared_distances(command, costs, alpha)
    assert d2[0, 2] == pytest.approx(0.2 + 2.0 * 0.2)
    assert np.all(np.diag(d2) == 0.0)
    assert penalty_coefficient(command, np.array([0.7, 0.7, 0.7])) == 0.0


def _harmonic(threshold: float, harmonic: int = 7, sign: int = 1) -> LawSpec:
    """H(h_j - c) (sign 1) or H(c - h_j) (sign -1); registers h1..h9 = 0..8, b1 = 9, c = 10."""
    row = (harmonic - 1, 10, OPCODE["-"], 9) if sign > 0 else (10, harmonic - 1, OPCODE["-"], 9)
    return LawSpec(instructions=[row], inputs=HARMONICS, constants=[threshold])


def _feedback(sign: int) -> LawSpec:
    """H(2 s'4) or H(0 - s'4); registers s'4 = 0, b1 = 1, constant 0.0 = 2."""
    row = (0, 0, OPCODE["+"], 1) if sign > 0 else (2, 0, OPCODE["-"], 1)
    return LawSpec(instructions=[row], inputs=["s'4"], constants=[0.0])


def _trace(rng: np.random.Generator, n: int = 3 * WARMUP_SAMPLES, amplitude: float = 0.05) -> Trace:
    t = np.arange(n) / 2000.0
    cp = -0.2 + 0.005 * rng.normal(size=(n, 16))
    cp[:, 3] += amplitude * np.sin(2 * np.pi * 37.0 * t)
    return Trace(eval_idx=0, kind="short", cp=np.ascontiguousarray(cp), lines=None, k0=400)


def test___command_term___zero_for_one_law_and_one_for_complementary_commands(
    rng: np.random.Generator,
) -> None:
    on, off = _harmonic(0.5), _harmonic(0.5, sign=-1)
    laws = [on, on, off]
    traces = [_trace(rng) for _ in laws]
    term = command_term(laws, traces, [True, True, True])
    np.testing.assert_allclose(term, [[0, 0, 1], [0, 0, 1], [1, 1, 0]], atol=1e-12)


def test___command_term_of_feedback_laws___compares_them_on_both_traces(rng: np.random.Generator) -> None:
    plus, minus = _feedback(1), _feedback(-1)
    quiet = _trace(rng, amplitude=0.0)
    term = command_term([plus, minus, plus], [_trace(rng), _trace(rng), quiet], [False, False, False])
    assert term[0, 1] == pytest.approx(1.0, abs=0.01)
    assert term[0, 2] == 0.0
    np.testing.assert_array_equal(term, term.T)
    assert np.all(np.diag(term) == 0.0)


def test___command_term___harmonic_law_against_a_feedback_law_uses_both_traces(
    rng: np.random.Generator,
) -> None:
    """h7 at 0.5 is ON 1/3 of the time whatever the trace; H(2 s'4) is ON half the time on a sine."""
    laws = [_harmonic(0.5), _feedback(1)]
    term = command_term(laws, [_trace(rng), _trace(rng)], [True, False])
    assert 0.3 < term[0, 1] < 0.7
    with pytest.raises(ValueError, match="one trace"):
        command_term(laws, [_trace(rng)], [True, False])


def test___kmeans___numbers_clusters_by_increasing_mean_cost(rng: np.random.Generator) -> None:
    good = rng.normal(size=(20, 2)) * 0.1 + [5.0, 0.0]
    bad = rng.normal(size=(20, 2)) * 0.1 + [-5.0, 0.0]
    points = np.vstack([bad, good])
    costs = np.concatenate([np.full(20, 1.2), np.full(20, 0.7)])
    clusters = cluster(points, costs, k=2)
    assert np.all(clusters.labels[20:] == 0)
    assert np.all(clusters.labels[:20] == 1)
    np.testing.assert_allclose(clusters.mean_cost, [0.7, 1.2])
    assert cluster(points, costs, k=2).labels.tolist() == clusters.labels.tolist()


def test___kmeans___never_asks_for_more_clusters_than_distinct_points() -> None:
    points = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    assert cluster(points, np.array([1.0, 1.0, 2.0]), k=5).centroids.shape == (2, 2)


def test___voronoi_cells___each_centroid_lies_in_its_own_cell(rng: np.random.Generator) -> None:
    centroids = rng.uniform(-1, 1, size=(5, 2))
    cells = voronoi_cells(centroids, (-1.2, 1.2, -1.2, 1.2))
    for k, cell in enumerate(cells):
        polygon = PolygonPath(cell)
        assert polygon.contains_point(centroids[k])
        assert not any(polygon.contains_point(c) for j, c in enumerate(centroids) if j != k)
