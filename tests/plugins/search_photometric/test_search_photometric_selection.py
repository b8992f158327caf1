"""Selection rules: discrete gradient, the paper's score (raw and normalised), the authors' vote."""

import torch

from lsgsfw_plugins.search_photometric.selection import discrete_gradient, paper_scores, window_vote


def test_discrete_gradient_is_central_average_and_one_sided_at_the_ends():
    losses = torch.tensor([4.0, 1.0, 0.0, 2.0, 2.5], dtype=torch.float64)
    expected = torch.tensor([3.0, (3.0 + 1.0) / 2, (1.0 + 2.0) / 2, (2.0 + 0.5) / 2, 0.5], dtype=torch.float64)
    assert torch.allclose(discrete_gradient(losses), expected)


def test_discrete_gradient_of_a_single_candidate_is_zero():
    assert discrete_gradient(torch.tensor([0.3])).tolist() == [0.0]


def test_raw_paper_score_matches_the_formula():
    losses = torch.tensor([0.5, 0.2, 0.4], dtype=torch.float64)
    grad = torch.tensor([0.3, 0.25, 0.2], dtype=torch.float64)
    expected = 0.8 * losses + 0.2 / (grad + 1e-3)
    assert torch.allclose(paper_scores(losses, 0.8, 0.2, 1e-3, normalize=False), expected)


def test_normalised_terms_lie_in_unit_range():
    losses = torch.rand(31, dtype=torch.float64)
    scores = paper_scores(losses, 0.8, 0.2, 1e-3, normalize=True)
    assert scores.min() >= 0.0 and scores.max() <= 1.0 + 1e-12


def test_normalised_score_of_a_constant_curve_is_finite():
    scores = paper_scores(torch.full((5,), 0.3, dtype=torch.float64), 0.8, 0.2, 1e-3, normalize=True)
    assert torch.isfinite(scores).all()


def test_window_vote_prefers_the_deep_interior_valley():
    # a shallow valley at 3 and a deep, steep one at 12; the global minimum is at the border (index 0)
    losses = torch.tensor([0.0, 0.50, 0.48, 0.47, 0.48, 0.50, 0.6, 0.7, 0.8, 0.7, 0.5, 0.3, 0.1, 0.3, 0.5, 0.7, 0.8, 0.9])
    index, how = window_vote(losses, window=5)
    assert (index, how) == (12, "window_vote")


def test_window_vote_falls_back_to_the_global_minimum():
    losses = torch.linspace(1.0, 0.0, 12)  # monotone: no interior minimum in any window
    assert window_vote(losses, window=10) == (11, "global_minimum")
    assert window_vote(torch.tensor([0.3, 0.1, 0.2]), window=10) == (1, "global_minimum")  # fewer than the window
