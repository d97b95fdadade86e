"""The packing term of Q: its estimate, the committed value, and what it does to rows, means and fits."""
import numpy as np
import pytest

from analysis.measures import errors, fits
from analysis.drivers import error_model


def test_the_estimate_recovers_a_known_packing_term_and_finds_none_where_there_is_none():
    rng = np.random.default_rng(3)
    n, s, tau = 400, 0.01, 0.02
    q = 1.0 + tau * rng.standard_normal(n) + s * rng.standard_normal(n)
    t = errors.estimate_packing_term(q, np.full(n, s))
    assert t.lower < tau < t.upper and abs(t.relative - tau) < 0.003
    flat = 1.0 + s * rng.standard_normal(n)
    t0 = errors.estimate_packing_term(flat, np.full(n, s))
    assert t0.relative < 0.003 and t0.lower == 0.0
    with pytest.raises(ValueError, match="3 or more values"):
        errors.estimate_packing_term([1.0, 1.1], [0.01, 0.01])


def test_the_block_likelihood_is_the_dense_one():
    """The restricted likelihood computed block by block (Sherman-Morrison, the determinant lemma) equals the
    dense formula, -log L = (log det V + log det X'V^-1X + r'V^-1 r) / 2, on rows of uneven packings and groups."""
    rng = np.random.default_rng(11)
    n = 23
    packings = rng.integers(0, 7, n)
    X = np.zeros((n, 2))
    X[np.arange(n), rng.integers(0, 2, n)] = 1.0
    y, e = 1.0 + 0.03 * rng.standard_normal(n), rng.uniform(0.005, 0.03, n)
    member = np.array([[1.0 if p == k else 0.0 for p in packings] for k in dict.fromkeys(packings)])
    taus = np.array([0.0, 0.004, 0.02, 0.1])
    dense = []
    for tau in taus:
        V = np.diag(e ** 2) + tau ** 2 * (packings[:, None] == packings[None, :])
        Vi = np.linalg.inv(V)
        A = X.T @ Vi @ X
        r = y - X @ np.linalg.solve(A, X.T @ Vi @ y)
        dense.append(0.5 * (np.linalg.slogdet(V)[1] + np.linalg.slogdet(A)[1] + r @ Vi @ r))
    assert errors._reml_rows(y, e, X, member, taus) == pytest.approx(dense, rel=1e-10, abs=1e-10)


def test_rows_of_two_orifices_over_the_same_fills_share_each_fills_offset_and_one_term():
    """Rows of two orifice sizes on the same fills: each size its own mean, each fill one relative offset at both
    sizes (the covariance of ``covariance(shared=True)``), one term."""
    rng = np.random.default_rng(5)
    n, s, tau = 80, 0.01, 0.02
    offset = tau * rng.standard_normal(n)                        # one per fill, at both sizes
    a = 1.0 * (1.0 + offset + s * rng.standard_normal(n))
    b = 5.0 * (1.0 + offset + s * rng.standard_normal(n))
    fills = list(range(n))
    t = errors.estimate_packing_term_rows(np.r_[a, b], np.r_[np.full(n, s), np.full(n, 5 * s)], [6] * n + [10] * n,
                                          fills + fills)
    assert t.lower < tau < t.upper and abs(t.relative - tau) < 0.005 and t.n == 2 * n
    # one group and a packing per row: the single-group estimate
    assert errors.estimate_packing_term_rows(a, np.full(n, s), [0] * n, fills) == errors.estimate_packing_term(a, np.full(n, s))
    with pytest.raises(ValueError, match="degrees of freedom"):
        errors.estimate_packing_term_rows([1.0, 1.1, 2.0], [0.01] * 3, [6, 6, 10], ["f1", "f2", "f1"])
    # three fills that agree within their errors: no term, and an upper end the data do not bound reads inf
    few = errors.estimate_packing_term_rows([1.0, 1.3, 0.7, 2.0, 2.6, 1.4], [0.3] * 3 + [0.6] * 3, [6] * 3 + [10] * 3,
                                            ["f1", "f2", "f3"] * 2)
    assert few.lower == 0.0 and (few.upper == float("inf")) is (few.as_dict()["interval_68"][1] is None)


def test_the_committed_packing_term_is_what_the_calibration_fills_give():
    m = error_model.measure(error_model.load(error_model.GOLDEN))
    t = m["packing_term"]
    assert t["relative"] == pytest.approx(errors.PACKING_TERM.relative, abs=5e-5)
    assert t["interval_68"] == pytest.approx([errors.PACKING_TERM.lower, errors.PACKING_TERM.upper], abs=5e-5)
    assert not set(errors.CALIBRATION_SEEDS) & set(errors.HELD_OUT_SEEDS)          # held out means held out


def test_rows_of_one_packing_share_the_term_and_a_mean_over_them_does_not_average_it_down():
    q, s = np.array([1.0, 1.0]), np.array([0.01, 0.01])
    shared = errors.covariance(q, s, ["a", "a"], 0.02)
    assert shared[0, 1] == pytest.approx(4e-4) and shared[0, 0] == pytest.approx(5e-4)
    assert errors.covariance(q, s, ["a", "b"], 0.02)[0, 1] == 0.0
    assert errors.covariance(q, s, ["a", "a"], 0.02, shared=False)[0, 1] == 0.0
    _, one_packing, _ = errors.mean_over_packings(q, s, ["a", "a"], 0.02)
    _, two_packings, _ = errors.mean_over_packings(q, s, ["a", "b"], 0.02)
    assert one_packing == pytest.approx(np.sqrt(0.01 ** 2 / 2 + 0.02 ** 2))
    assert two_packings == pytest.approx(np.sqrt((0.01 ** 2 + 0.02 ** 2) / 2))
    assert errors.total_stderr(2.0, 0.03, 0.02) == pytest.approx(0.05)


def test_clopper_pearson_intervals():
    lo, hi = errors.binomial_interval(7, 10, 0.95)
    assert lo == pytest.approx(0.3475, abs=1e-3) and hi == pytest.approx(0.9333, abs=1e-3)
    assert errors.binomial_interval(10, 10)[1] == 1.0 and errors.binomial_interval(0, 10)[0] == 0.0


def test_a_term_shared_by_every_row_of_a_series_widens_k_more_than_the_same_term_per_row():
    from analysis.model.theory import beverloo_array, PAPER
    do = np.array([6e-3, 7e-3, 8e-3, 9e-3, 10e-3])
    q = beverloo_array(do, 1e-3, 1470.0, PAPER.C, 1.7, 9.81)
    s = 0.005 * q
    plain = fits.fit_k(do, q, s, 1470.0, 1e-3)
    indep = fits.fit_k(do, q, errors.covariance(q, s, ["p"] * 5, 0.0133, shared=False), 1470.0, 1e-3)
    shared = fits.fit_k(do, q, errors.covariance(q, s, ["p"] * 5, 0.0133, shared=True), 1470.0, 1e-3)
    assert plain.value == pytest.approx(1.7, abs=1e-6) and shared.value == pytest.approx(1.7, abs=1e-6)
    assert plain.stderr < indep.stderr < shared.stderr
    assert shared.details["chi2"] == pytest.approx(0.0, abs=1e-8)
