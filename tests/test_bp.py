"""The team graph's message passing (clips_fusion.bp): the factored messages against the plain sums."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp

from clips_fusion.bp import exp_factor, factored_message, log_marginal_over_rows, pair_messages, team_bp


def _reference(M, inc, rho):
    with np.errstate(divide="ignore", invalid="ignore"):
        return logsumexp(M.astype(float) / rho + inc[:, None].astype(float), axis=0)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.sampled_from([1.0, 0.6, 0.25]),
       st.sampled_from([1.0, 30.0, 300.0]), st.booleans(), st.integers(0, 2**31 - 1))
def test_factored_message_agrees_with_the_plain_log_sum_exp(n_rows, n_cols, rho, spread, transpose, seed):
    """Both directions of an exponentiated factor give log Σ_i exp(M_ij/ρ + inc_i), also where the
    factor and the incoming messages span hundreds of nats (the columns that underflow in float32 are
    summed directly) and where some entries are ruled out (−inf)."""
    rng = np.random.default_rng(seed)
    M = rng.normal(0, spread, (n_rows, n_cols)).astype(np.float32)
    M[rng.random(M.shape) < 0.15] = -np.inf
    f = exp_factor(M, rho)
    if transpose:  # the message the other way: over the columns of M
        M, f = M.T, f.T
    inc = rng.normal(0, spread, M.shape[0]).astype(np.float32)
    ref = _reference(M, inc, rho)
    got = factored_message(f, inc)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    ok = np.isfinite(ref)
    np.testing.assert_allclose(got[ok], ref[ok], rtol=1e-5, atol=2e-3)
    plain = log_marginal_over_rows(M * np.float32(1 / rho), inc)
    np.testing.assert_allclose(plain[ok], ref[ok], rtol=1e-5, atol=2e-3)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 300), st.integers(1, 300), st.sampled_from([1.0, 0.6]), st.sampled_from([1.0, 100.0]),
       st.integers(0, 2**31 - 1))
def test_pair_messages_are_the_two_factored_messages(n_rows, n_cols, rho, spread, seed):
    """The blocked pass over E gives both directions' messages (here in blocks of at least 16 rows,
    many of them and a ragged last one, or a single block)."""
    import clips_fusion.bp as bp

    rng = np.random.default_rng(seed)
    M = rng.normal(0, spread, (n_rows, n_cols)).astype(np.float32)
    f = exp_factor(M, rho)
    inc_r = rng.normal(0, spread, n_rows).astype(np.float32)
    inc_c = rng.normal(0, spread, n_cols).astype(np.float32)
    block = bp._BLOCK_FLOATS
    try:
        bp._BLOCK_FLOATS = 16 * 7  # small blocks: many of them, and a ragged last one
        to_cols, to_rows = pair_messages(f, inc_r, inc_c)
    finally:
        bp._BLOCK_FLOATS = block
    np.testing.assert_allclose(to_cols, factored_message(f, inc_r), rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(to_rows, factored_message(f.T, inc_c), rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(to_rows, _reference(M.T, inc_c, rho), rtol=1e-5, atol=2e-3)


def test_exp_factor_is_scaled_so_nothing_overflows():
    """E ≤ 1 with a 1 in every row and every column, whatever the factor's range, and
    exp(r_i) E_ij exp(c_j) = exp(M_ij/ρ) wherever E_ij has not underflowed."""
    rng = np.random.default_rng(1)
    M = rng.normal(-500, 20, (30, 20)).astype(np.float32)
    f = exp_factor(M, 0.6)
    assert f.E.max() == 1.0 and np.all(f.E >= 0)
    assert np.all(f.E.max(axis=0) == 1.0) and np.all(f.E.max(axis=1) == 1.0)
    seen = f.E > 1e-30
    assert seen.mean() > 0.1
    back = np.log(f.E[seen]) + (f.r[:, None] + f.c[None, :])[seen]
    np.testing.assert_allclose(back, (M / np.float32(0.6))[seen], rtol=1e-5, atol=1e-2)


def test_a_message_into_no_support_is_minus_infinity():
    f = exp_factor(np.zeros((3, 2), np.float32))
    assert np.all(factored_message(f, np.full(3, -np.inf, np.float32)) == -np.inf)


def test_team_bp_refuses_a_pair_given_twice():
    M = np.zeros((2, 3), np.float32)
    with pytest.raises(ValueError, match="given twice"):
        team_bp({"a": np.zeros(2), "b": np.zeros(3)}, {("a", "b"): M, ("b", "a"): M.T}, {})


def test_team_bp_agrees_with_a_plain_sweep():
    """One undamped sweep of fractional BP on a triangle, written out with the plain sums."""
    rng = np.random.default_rng(5)
    sizes = {"a": 7, "b": 5, "c": 6}
    unary = {k: rng.normal(0, 3, n) for k, n in sizes.items()}
    factors = {("a", "b"): rng.normal(0, 40, (7, 5)), ("a", "c"): rng.normal(0, 40, (7, 6)),
               ("b", "c"): rng.normal(0, 40, (5, 6))}
    factors = {k: v.astype(np.float32) for k, v in factors.items()}
    rho = 0.6
    msgs0 = {(a, b): rng.normal(0, 2, sizes[b]) for a in sizes for b in sizes if a != b}
    got, _ = team_bp(unary, factors, msgs0, rho=rho, damping=0.0, iterations=1)
    for (a, b) in msgs0:
        M = factors[(a, b)] if (a, b) in factors else factors[(b, a)].T
        inc = unary[a] + rho * sum(msgs0[(c, a)] for c in sizes if c not in (a, b)) - (1 - rho) * msgs0[(b, a)]
        ref = _reference(M, inc.astype(np.float32), rho)
        np.testing.assert_allclose(got[(a, b)], ref - ref.max(), atol=2e-3)


def test_team_bp_takes_per_edge_weights():
    """A mapping of one weight per pair is the scalar weight when they are all equal, and each edge
    its own ρ otherwise (one undamped sweep written out)."""
    rng = np.random.default_rng(7)
    sizes = {"a": 6, "b": 5, "c": 4}
    unary = {k: rng.normal(0, 3, n) for k, n in sizes.items()}
    factors = {("a", "b"): rng.normal(0, 20, (6, 5)), ("a", "c"): rng.normal(0, 20, (6, 4)),
               ("b", "c"): rng.normal(0, 20, (5, 4))}
    factors = {k: v.astype(np.float32) for k, v in factors.items()}
    msgs0 = {(a, b): rng.normal(0, 2, sizes[b]) for a in sizes for b in sizes if a != b}
    same, inc_same = team_bp(unary, factors, msgs0, rho={k: 0.6 for k in factors}, damping=0.0, iterations=3)
    scalar, inc_scalar = team_bp(unary, factors, msgs0, rho=0.6, damping=0.0, iterations=3)
    for e in scalar:
        np.testing.assert_allclose(same[e], scalar[e], atol=1e-9)
    w = {("a", "b"): 0.4, ("c", "a"): 0.7, ("b", "c"): 1.0}  # either orientation of a pair
    got, into = team_bp(unary, factors, msgs0, rho=w, damping=0.0, iterations=1)
    rho = lambda a, b: w.get((a, b), w.get((b, a)))  # noqa: E731
    for (a, b) in msgs0:
        M = factors[(a, b)] if (a, b) in factors else factors[(b, a)].T
        inc = unary[a] + sum(rho(c, a) * msgs0[(c, a)] for c in sizes if c not in (a, b)) - (1 - rho(a, b)) * msgs0[(b, a)]
        ref = _reference(M, inc.astype(np.float32), rho(a, b))
        np.testing.assert_allclose(got[(a, b)], ref - ref.max(), atol=2e-3)
    for a in sizes:
        np.testing.assert_allclose(into[a], sum(rho(c, a) * got[(c, a)] for c in sizes if c != a), atol=1e-9)


def test_fractional_bp_on_a_group_held_together_counts_its_evidence_right_only_at_rho_2_over_n():
    """n members whose pair factors are equalities (they stand together), one of them with evidence
    u (a span of 2 nats): the exact marginal of every member is u.  Fractional BP's beliefs solve
    b = u + ρ (n − 1) b / 2: exact at ρ = 2 / n, 2.5-fold at ρ = 0.6 with n = 4, and with no fixed point
    at ρ = 0.6 from n = 5 (the beliefs run away to the factor's own −200 nats): the nineteenth
    session's teams of five that entered together (JointParams.together_radius_m)."""
    H = 3
    eq = np.where(np.eye(H, dtype=bool), 0.0, -200.0).astype(np.float32)
    u1 = np.array([0.0, -1.0, -2.0])

    def span(n, rho):
        names = [f"m{k}" for k in range(n)]
        unary = {m: (u1 if k == 0 else np.zeros(H)) for k, m in enumerate(names)}
        factors = {(a, b): eq for i, a in enumerate(names) for b in names[i + 1:]}
        _, into = team_bp(unary, factors, {}, rho=rho, damping=0.0, iterations=200, tolerance_nats=1e-12)
        b = unary[names[1]] + into[names[1]]
        return float(b.max() - b.min())

    for n in (4, 5, 6):
        assert span(n, 2.0 / n) == pytest.approx(2.0, abs=1e-3)
    assert span(4, 0.6) == pytest.approx(5.0, abs=1e-2)
    assert span(5, 0.6) > 100.0


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 200), st.integers(1, 200), st.sampled_from([1.0, 0.6, 0.25]),
       st.sampled_from([1.0, 30.0, 300.0]), st.booleans(), st.integers(0, 2**31 - 1))
def test_a_factor_not_kept_gives_the_kept_values_to_the_bit(n_rows, n_cols, rho, spread, ruled_out, seed):
    """``exp_factor(keep=False)`` computes the same offsets as the kept factor, its blocks of ``E``
    (:meth:`ExpFactor.rows`) hold the kept ``E``'s values, and :func:`pair_messages` gives the same
    messages to the bit (the same blocks, here many small ones and a ragged last one); rows and entries
    ruled out (−inf) included."""
    import clips_fusion.bp as bp

    rng = np.random.default_rng(seed)
    M = (rng.normal(0, spread, (n_rows, n_cols)) - rng.uniform(0, 400)).astype(np.float32)
    if ruled_out:
        M[rng.random(M.shape) < 0.15] = -np.inf
        M[rng.integers(n_rows)] = -np.inf
    inc_r = rng.normal(0, spread, n_rows).astype(np.float32)
    inc_c = rng.normal(0, spread, n_cols).astype(np.float32)
    block = bp._BLOCK_FLOATS
    try:
        bp._BLOCK_FLOATS = 16 * 7
        kept, lazy = exp_factor(M, rho), exp_factor(M, rho, keep=False)
        assert lazy.E is None and lazy.M is M
        assert np.array_equal(kept.r, lazy.r) and np.array_equal(kept.c, lazy.c)
        assert np.array_equal(kept.E, np.vstack([lazy.rows(k, k + 5) for k in range(0, n_rows, 5)]))
        for a, b in zip(pair_messages(kept, inc_r, inc_c), pair_messages(lazy, inc_r, inc_c)):
            assert np.array_equal(a, b)
        # factored_message sums a lazy factor block by block (the rounding of the sum may differ)
        for f, g, inc in ((kept, lazy, inc_r), (kept.T, lazy.T, inc_c)):
            want, got = factored_message(f, inc), factored_message(g, inc)
            assert np.array_equal(np.isfinite(want), np.isfinite(got))
            np.testing.assert_allclose(got[np.isfinite(want)], want[np.isfinite(want)], rtol=1e-5, atol=1e-3)
    finally:
        bp._BLOCK_FLOATS = block


def test_team_bp_within_a_memory_budget_gives_the_same_messages_to_the_bit():
    """``max_exp_bytes``: the pairs whose exponentiated factor does not fit are exponentiated block by
    block in every sweep; messages and incoming sums equal those of the call that keeps every factor."""
    import clips_fusion.bp as bp

    rng = np.random.default_rng(11)
    sizes = {"a": 40, "b": 33, "c": 57, "d": 21}
    unary = {k: rng.normal(0, 3, n) for k, n in sizes.items()}
    names = list(sizes)
    factors = {(a, b): (rng.normal(0, 60, (sizes[a], sizes[b])) - 50).astype(np.float32)
               for i, a in enumerate(names) for b in names[i + 1:]}
    msgs0 = {(a, b): rng.normal(0, 2, sizes[b]) for a in sizes for b in sizes if a != b}
    seen = []
    exp = bp.exp_factor

    def spy(M, rho=1.0, *, keep=True):
        seen.append(keep)
        return exp(M, rho, keep=keep)

    block = bp._BLOCK_FLOATS
    try:
        bp._BLOCK_FLOATS = 16 * 9
        want = team_bp(unary, factors, msgs0, rho=0.6, iterations=6)
        bp.exp_factor = spy
        for budget in (0, 2 * 40 * 33 * 4):  # none kept; some kept
            seen.clear()
            got = team_bp(unary, factors, msgs0, rho=0.6, iterations=6, max_exp_bytes=budget)
            assert (not any(seen)) if budget == 0 else (any(seen) and not all(seen))
            for w, g in zip(want, got):
                assert w.keys() == g.keys()
                for k in w:
                    assert np.array_equal(w[k], g[k]), k
    finally:
        bp.exp_factor = exp
        bp._BLOCK_FLOATS = block
