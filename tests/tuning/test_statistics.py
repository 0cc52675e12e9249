"""Rank-sum comparisons of optimizer runs: Holm's adjustment and the A12 effect size."""

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from cam_cosim.tuning.statistics import compare_runs, holm, vargha_delaney


def test_holm_multiplies_by_the_rank_and_keeps_the_order():
    # sorted 0.01, 0.02, 0.04 -> 0.03, 0.04, 0.04 (the last is raised to its predecessor)
    assert holm([0.04, 0.01, 0.02]) == pytest.approx([0.04, 0.03, 0.04])
    assert holm([0.5, 0.6]) == pytest.approx([1.0, 1.0])        # capped at 1
    assert holm([0.2]) == pytest.approx([0.2])                  # one test: unchanged


def test_a12_is_the_probability_of_ending_lower():
    assert vargha_delaney([1, 2, 3], [4, 5, 6]) == 1.0
    assert vargha_delaney([4, 5, 6], [1, 2, 3]) == 0.0
    assert vargha_delaney([1, 2], [1, 2]) == 0.5
    assert vargha_delaney([1, 3], [2]) == 0.5


def test_compare_runs_tests_every_pair_and_adjusts_over_all_of_them():
    rng = np.random.default_rng(3)
    good = rng.normal(1.0, 0.1, 10)
    bad = rng.normal(2.0, 0.1, 10)
    same = rng.normal(1.0, 0.1, 10)
    out = compare_runs({"issa": good, "ssa": bad, "abc": same})
    assert [(c.a, c.b) for c in out] == [("issa", "ssa"), ("issa", "abc"), ("ssa", "abc")]
    raw = [mannwhitneyu(good, bad).pvalue, mannwhitneyu(good, same).pvalue,
           mannwhitneyu(bad, same).pvalue]
    assert [c.p for c in out] == pytest.approx(raw)
    assert [c.p_holm for c in out] == pytest.approx(holm(raw))
    assert out[0].a12 == 1.0 and out[0].p_holm < 0.001      # all of issa below all of ssa
    assert out[1].p_holm > 0.05                              # no claim where there is none
    assert compare_runs({"issa": good}) == []
