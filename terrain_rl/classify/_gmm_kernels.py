"""Every class's mixture scored in one pass: the Gaussians as quadratic forms, one matrix product for all.

log N(z | μ, Σ) is a quadratic in z: −½ zᵀPz + (Pμ)ᵀz + const with P = Σ⁻¹. Writing zᵀPz over the products
z_i z_j (i ≤ j) turns every component of every class into one column of a single matrix product, which BLAS
runs near the core's peak, instead of one triangular solve per component. The log-sum-exps that follow (over
each class's components, then over the classes) are compiled passes, with an ``exp`` the compiler vectorises.
Blocks of rows are independent, so they run on a few threads (:mod:`._blocks`).

The expansion is exact algebra; in float64 it agrees with scikit-learn's ``score_samples`` to about 1e-12 on
standardised features (the tests hold it to 1e-9).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from ._blocks import run_in_blocks

_LOG_2PI = np.log(2.0 * np.pi)

#: Rows per block: each block's products and scores stay in the core's cache.
BLOCK_ROWS = 2048


@dataclass(frozen=True)
class QuadraticBank:
    """All components of all classes as columns: ``scores = [z_i z_j …, z, 1] @ weights``."""

    full: bool  # products z_i z_j of z extended by a 1 (i ≤ j, row-major), or [z_i², z, 1] (diagonal precisions)
    weights: np.ndarray  # (pairs + features + 1, components): quadratic, linear and constant parts
    class_start: np.ndarray  # (classes + 1,) each class's first column


def _precisions(mixture) -> tuple[np.ndarray, np.ndarray]:
    """(precision matrices (k, d, d), log det of each precision's Cholesky factor) of a fitted mixture."""
    chol = np.asarray(mixture.precisions_cholesky_, dtype=np.float64)
    k, d = mixture.means_.shape
    kind = mixture.covariance_type
    if kind == "full":
        return np.einsum("kij,klj->kil", chol, chol), np.array([np.log(np.diag(c)).sum() for c in chol])
    if kind == "tied":
        precision = chol @ chol.T
        return np.broadcast_to(precision, (k, d, d)), np.full(k, np.log(np.diag(chol)).sum())
    if kind == "diag":
        return np.stack([np.diag(c**2) for c in chol]), np.log(chol).sum(axis=1)
    return np.stack([np.eye(d) * c**2 for c in chol]), d * np.log(chol)  # spherical


def quadratic_bank(mixtures) -> QuadraticBank:
    """The bank of every mixture's components, classes in order (a mixture per class)."""
    d = mixtures[0].means_.shape[1]
    precisions, log_dets, means, log_weights, sizes = [], [], [], [], []
    for mixture in mixtures:
        p, log_det = _precisions(mixture)
        precisions.append(p)
        log_dets.append(log_det)
        means.append(np.asarray(mixture.means_, dtype=np.float64))
        log_weights.append(np.log(mixture.weights_))
        sizes.append(p.shape[0])
    P = np.concatenate(precisions)
    mu = np.concatenate(means)
    diagonal = all(np.count_nonzero(p - np.diag(np.diag(p))) == 0 for p in P)
    linear = np.einsum("kij,kj->ki", P, mu)
    constant = (np.concatenate(log_weights) + np.concatenate(log_dets) - 0.5 * d * _LOG_2PI
                - 0.5 * np.einsum("ki,ki->k", linear, mu))
    if diagonal:
        squares = -0.5 * np.diagonal(P, axis1=1, axis2=2)
        weights = np.vstack([squares.T, linear.T, constant[None, :]])
    else:
        # z extended by a 1: every term, quadratic, linear and constant, is a product z_i z_j with i ≤ j ≤ d
        extended = np.zeros((P.shape[0], d + 1, d + 1))
        extended[:, :d, :d] = -0.5 * P
        extended[:, :d, d] = extended[:, d, :d] = 0.5 * linear
        extended[:, d, d] = constant
        rows, cols = np.triu_indices(d + 1)
        weights = (extended[:, rows, cols] * np.where(rows == cols, 1.0, 2.0)).T
    return QuadraticBank(not diagonal, np.ascontiguousarray(weights),
                         np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64))


@numba.njit(cache=True, nogil=True)
def _standardise_row(x, mean, scale, z) -> bool:
    """z = (x − mean) / scale; False (and z zeroed) if x has a non-finite value."""
    ok = True
    for i in range(x.size):
        v = x[i]
        if not np.isfinite(v):
            ok = False
        z[i] = (v - mean[i]) / scale[i]
    if not ok:
        z[:] = 0.0
    return ok


@numba.njit(cache=True, nogil=True)
def _full_terms_kernel(x, mean, scale, terms, finite):
    """Each row's terms of the quadratic forms: the products z_i z_j (i ≤ j, row-major) of z = (x − mean) /
    scale extended by a 1, so the linear and constant terms are products too. A row with a non-finite value is
    flagged and scored on zeros (its result is discarded)."""
    n, d = x.shape
    z = np.empty(d + 1)
    z[d] = 1.0
    for r in range(n):
        finite[r] = _standardise_row(x[r], mean, scale, z[:d])
        row = terms[r]
        t = 0
        for i in range(d + 1):
            # a slice per i, and no other store in the loop, let the compiler vectorise the products
            segment = row[t:t + d + 1 - i]
            zi = z[i]
            for j in range(d + 1 - i):
                segment[j] = zi * z[i + j]
            t += d + 1 - i


@numba.njit(cache=True, nogil=True)
def _diagonal_terms_kernel(x, mean, scale, terms, finite):
    """As :func:`_full_terms_kernel` with only the squares z_i², for banks whose precisions are diagonal."""
    n, d = x.shape
    z = np.empty(d)
    for r in range(n):
        finite[r] = _standardise_row(x[r], mean, scale, z)
        for i in range(d):
            terms[r, i] = z[i] * z[i]
            terms[r, d + i] = z[i]
        terms[r, 2 * d] = 1.0


@numba.njit(cache=True, nogil=True)
def _shift_by_class_best_kernel(scores, class_start, best):
    """Subtract each class's best component score in place, so the exponentials cannot overflow."""
    for r in range(scores.shape[0]):
        for c in range(class_start.size - 1):
            top = -np.inf
            for k in range(class_start[c], class_start[c + 1]):
                top = max(top, scores[r, k])
            best[r, c] = top
            for k in range(class_start[c], class_start[c + 1]):
                scores[r, k] -= top


#: Cody and Waite's split of ln 2 (fdlibm's): n · LN2_HI is exact for the n an exponent can take.
_LN2_HI, _LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10
_LOG2_E = 1.4426950408889634
#: 1.5 · 2^52: adding it rounds x · log2 e to an integer, which then sits in the sum's low bits.
_SHIFTER = 6755399441055744.0
_SHIFTER_BITS = int(np.array([_SHIFTER]).view(np.int64)[0])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _exp_kernel(values, scratch):
    """exp in place, to ~1.5 ulp, for values ≤ 700 (here: scores shifted by their class's best, all ≤ 0);
    below −700 it gives exp(−700), which beside the best component's 1 is nothing.

    exp(x) = 2^n · exp(r), n = round(x · log2 e), |r| ≤ ln 2 / 2, exp(r) by its Taylor series to r¹² (the
    remainder is < 2e-16 relative), 2^n built from n's bits. Written as three branch-free loops over
    contiguous memory so that the compiler vectorises them: twice as fast as NumPy's exp, which is scalar for
    float64 on AVX2 cores (and llvmlite has no vector math library to call)."""
    flat = values.reshape(-1)
    powers = scratch.reshape(-1)[:flat.size]
    for i in range(flat.size):
        x = max(flat[i], -700.0)
        shifted = x * _LOG2_E + _SHIFTER
        n = shifted - _SHIFTER
        r = (x - n * _LN2_HI) - n * _LN2_LO
        p = 1.0 / 479001600.0
        p = p * r + 1.0 / 39916800.0
        p = p * r + 1.0 / 3628800.0
        p = p * r + 1.0 / 362880.0
        p = p * r + 1.0 / 40320.0
        p = p * r + 1.0 / 5040.0
        p = p * r + 1.0 / 720.0
        p = p * r + 1.0 / 120.0
        p = p * r + 1.0 / 24.0
        p = p * r + 1.0 / 6.0
        p = p * r + 0.5
        p = p * r + 1.0
        flat[i] = p * r + 1.0
        powers[i] = shifted
    bits = powers.view(np.int64)
    for i in range(bits.size):
        bits[i] = (bits[i] - _SHIFTER_BITS + 1023) << 52
    for i in range(flat.size):
        flat[i] *= powers[i]


@numba.njit(cache=True, nogil=True)
def _class_loglik_kernel(exp_scores, class_start, best, loglik):
    """log p(z | c) = best + log Σ_k exp(score_k − best) for every row and class."""
    for r in range(exp_scores.shape[0]):
        for c in range(class_start.size - 1):
            total = 0.0
            for k in range(class_start[c], class_start[c + 1]):
                total += exp_scores[r, k]
            loglik[r, c] = best[r, c] + np.log(total)


@numba.njit(cache=True, nogil=True)
def _joint_shift_kernel(loglik, log_prior, finite, joint, best, familiarity):
    """joint = log p(z | c) + log π_c, shifted by its row maximum (so ``exp`` gives the unnormalised
    posteriors); the maximum-posterior class and the familiarity max_c log p(z | c). NaN rows where not
    finite."""
    n, classes = loglik.shape
    for r in range(n):
        if not finite[r]:
            joint[r, :] = np.nan
            familiarity[r] = np.nan
            best[r] = 0
            continue
        top, arg, known = -np.inf, 0, -np.inf
        for c in range(classes):
            value = loglik[r, c] + log_prior[c]
            joint[r, c] = value
            known = max(known, loglik[r, c])
            if value > top:
                top, arg = value, c
        for c in range(classes):
            joint[r, c] -= top
        best[r] = arg
        familiarity[r] = known


@numba.njit(cache=True, nogil=True)
def _normalise_rows_kernel(values):
    for r in range(values.shape[0]):
        total = 0.0
        for c in range(values.shape[1]):
            total += values[r, c]
        for c in range(values.shape[1]):
            values[r, c] /= total


class _Scratch(threading.local):
    """One thread's work arrays, reused block after block: fresh ones would page-fault megabytes per block."""

    def arrays(self, bank: QuadraticBank, rows: int, classes: int):
        shape = (rows, bank.weights.shape[0], bank.weights.shape[1], classes)
        if getattr(self, "shape", None) != shape:
            self.shape = shape
            self.terms = np.empty(shape[:2])
            self.scores = np.empty((rows, shape[2]))
            self.best = np.empty((rows, classes))
            self.powers = np.empty((rows, shape[2]))
        return self.terms, self.scores, self.best, self.powers


_SCRATCH = _Scratch()


def _score_block(bank: QuadraticBank, x, mean, scale, loglik, finite) -> None:
    n = x.shape[0]
    terms, scores, best, powers = _SCRATCH.arrays(bank, BLOCK_ROWS, loglik.shape[1])
    terms, scores, best = terms[:n], scores[:n], best[:n]
    (_full_terms_kernel if bank.full else _diagonal_terms_kernel)(x, mean, scale, terms, finite)
    np.matmul(terms, bank.weights, out=scores)
    _shift_by_class_best_kernel(scores, bank.class_start, best)
    _exp_kernel(scores, powers)
    _class_loglik_kernel(scores, bank.class_start, best, loglik)


class Scores(NamedTuple):
    """:func:`score`'s result; ``posteriors``, ``best`` and ``familiarity`` only when priors were given."""

    finite: np.ndarray  # (n,) rows without a non-finite feature
    loglik: np.ndarray  # (n, classes) log p(z | c); meaningless where not finite
    posteriors: np.ndarray | None  # (n, classes) P(c | z), NaN rows where not finite
    best: np.ndarray | None  # (n,) maximum-posterior class index (0 where not finite)
    familiarity: np.ndarray | None  # (n,) max_c log p(z | c), NaN where not finite


def score(mixtures, X: np.ndarray, mean: np.ndarray, scale: np.ndarray, log_prior: np.ndarray | None = None,
          threads: int | None = None) -> Scores:
    """Score raw feature rows ``X`` (standardised as z = (X − mean) / scale) under every class's mixture and,
    with ``log_prior``, decide them by Bayes' rule; blocks of rows run on ``threads`` threads (default: every
    core this process may use). The result does not depend on the number of threads."""
    bank = quadratic_bank(mixtures)
    X = np.ascontiguousarray(X, dtype=np.float64)
    mean = np.ascontiguousarray(mean, dtype=np.float64)
    scale = np.ascontiguousarray(scale, dtype=np.float64)
    n, classes = X.shape[0], len(mixtures)
    finite = np.empty(n, dtype=np.bool_)
    loglik = np.empty((n, classes))
    decide = log_prior is not None
    if decide:
        log_prior = np.ascontiguousarray(log_prior, dtype=np.float64)
        posteriors = np.empty((n, classes))
        best = np.empty(n, dtype=np.int64)
        familiarity = np.empty(n)

    def run(rows):
        _score_block(bank, X[rows], mean, scale, loglik[rows], finite[rows])
        if decide:
            _joint_shift_kernel(loglik[rows], log_prior, finite[rows], posteriors[rows], best[rows],
                                familiarity[rows])
            np.exp(posteriors[rows], out=posteriors[rows])
            _normalise_rows_kernel(posteriors[rows])

    run_in_blocks(run, n, BLOCK_ROWS, threads)
    if decide:
        return Scores(finite, loglik, posteriors, best, familiarity)
    return Scores(finite, loglik, None, None, None)
