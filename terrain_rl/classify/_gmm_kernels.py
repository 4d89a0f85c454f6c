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

#: Rows per block: the 19-feature cell model's terms of a block are 3.4 MB, in the shared cache; 512 or 1,024
#: rows ran no faster on two threads (the product is less efficient on short blocks), 256 a third slower.
BLOCK_ROWS = 2048


@dataclass(frozen=True)
class QuadraticBank:
    """All components of all classes as rows: ``scores = weights @ [z_i z_j …, z, 1]``, a column per sample."""

    full: bool  # products z_i z_j of z extended by a 1 (i ≤ j, row-major), or [z_i², z, 1] (diagonal precisions)
    weights: np.ndarray  # (components, pairs + features + 1): quadratic, linear and constant parts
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
        weights = np.hstack([squares, linear, constant[:, None]])
    else:
        # z extended by a 1: every term, quadratic, linear and constant, is a product z_i z_j with i ≤ j ≤ d
        extended = np.zeros((P.shape[0], d + 1, d + 1))
        extended[:, :d, :d] = -0.5 * P
        extended[:, :d, d] = extended[:, d, :d] = 0.5 * linear
        extended[:, d, d] = constant
        rows, cols = np.triu_indices(d + 1)
        weights = extended[:, rows, cols] * np.where(rows == cols, 1.0, 2.0)
    return QuadraticBank(not diagonal, np.ascontiguousarray(weights),
                         np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64))


@numba.njit(cache=True, nogil=True)
def _standardise_kernel(x, mean, scale, z, finite):
    """z = (x − mean) / scale, a row per feature and a column per sample (so the passes after it run along
    contiguous memory, which the compiler vectorises); a sample with a non-finite value is flagged and its
    column zeroed (it is scored on zeros and the result discarded)."""
    n, d = x.shape
    for r in range(n):
        finite[r] = True
    for i in range(d):
        row = z[i]
        m, s = mean[i], scale[i]
        for r in range(n):
            row[r] = x[r, i]
        for r in range(n):
            v = row[r]
            finite[r] &= np.isfinite(v)
            row[r] = (v - m) / s
    for r in range(n):
        if not finite[r]:
            for i in range(d):
                z[i, r] = 0.0


@numba.njit(cache=True, nogil=True)
def _full_terms_kernel(z, terms):
    """The terms of the quadratic forms, a row each: the products z_i z_j (i ≤ j, row-major) of z extended by a
    1 (its last row), so the linear and constant terms are products too."""
    rows, n = z.shape
    t = 0
    for i in range(rows):
        zi = z[i]
        for j in range(i, rows):
            zj = z[j]
            out = terms[t]
            for r in range(n):
                out[r] = zi[r] * zj[r]
            t += 1


@numba.njit(cache=True, nogil=True)
def _diagonal_terms_kernel(z, terms):
    """As :func:`_full_terms_kernel` with only the squares z_i², then z and a 1, for banks whose precisions are
    diagonal."""
    d, n = z.shape
    for i in range(d):
        zi = z[i]
        square, linear = terms[i], terms[d + i]
        for r in range(n):
            square[r] = zi[r] * zi[r]
            linear[r] = zi[r]
    ones = terms[2 * d]
    for r in range(n):
        ones[r] = 1.0


@numba.njit(cache=True, nogil=True)
def _shift_by_class_best_kernel(scores, class_start, best):
    """Subtract each class's best component score (a row per component, a column per sample) in place, so the
    exponentials cannot overflow; ``best`` gets a row per class."""
    n = scores.shape[1]
    for c in range(class_start.size - 1):
        top = best[c]
        first = scores[class_start[c]]
        for r in range(n):
            top[r] = first[r]
        for k in range(class_start[c] + 1, class_start[c + 1]):
            row = scores[k]
            for r in range(n):
                top[r] = max(top[r], row[r])
        for k in range(class_start[c], class_start[c + 1]):
            row = scores[k]
            for r in range(n):
                row[r] -= top[r]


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
def _class_loglik_kernel(exp_scores, class_start, best, total, loglik):
    """log p(z | c) = best + log Σ_k exp(score_k − best) for every sample and class: the sums along the
    components' rows (``total``, a row per class), then ``loglik`` a row per sample."""
    n = exp_scores.shape[1]
    for c in range(class_start.size - 1):
        sums = total[c]
        for r in range(n):
            sums[r] = 0.0
        for k in range(class_start[c], class_start[c + 1]):
            row = exp_scores[k]
            for r in range(n):
                sums[r] += row[r]
    for r in range(n):
        for c in range(class_start.size - 1):
            loglik[r, c] = best[c, r] + np.log(total[c, r])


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
def _normalise_rows_kernel(values, finite):
    """Each finite row divided by its sum; the others NaN."""
    for r in range(values.shape[0]):
        if not finite[r]:
            values[r, :] = np.nan
            continue
        total = 0.0
        for c in range(values.shape[1]):
            total += values[r, c]
        for c in range(values.shape[1]):
            values[r, c] /= total


class _Scratch(threading.local):
    """One thread's work arrays, reused block after block: fresh ones would page-fault megabytes per block. Flat,
    so that a short block's arrays are contiguous views of their first elements."""

    def arrays(self, bank: QuadraticBank, rows: int, features: int, classes: int):
        shape = (rows, bank.weights.shape[0], bank.weights.shape[1], features, classes)
        if getattr(self, "shape", None) != shape:
            self.shape = shape
            self.z = np.empty((features + 1) * rows)
            self.terms = np.empty(shape[2] * rows)
            self.scores = np.empty(shape[1] * rows)
            self.powers = np.empty(shape[1] * rows)
            self.best = np.empty(classes * rows)
            self.total = np.empty(classes * rows)
        return self


_SCRATCH = _Scratch()


def _score_block(bank: QuadraticBank, x, mean, scale, loglik, finite) -> None:
    """Every class's log-likelihood of a block of rows. The block is worked on transposed (a row per feature,
    term and component, a column per sample): the passes around the product then run along contiguous rows
    and vectorise (the 19-feature cell model's stages besides the product, 0.7 → 0.45 ms a 2,048-row block with
    the block in cache; end to end, where the product and memory dominate, about 7 % on two threads)."""
    n, d = x.shape
    components, n_terms = bank.weights.shape
    classes = loglik.shape[1]
    work = _SCRATCH.arrays(bank, BLOCK_ROWS, d, classes)
    z = work.z[:(d + 1) * n].reshape(d + 1, n)
    terms = work.terms[:n_terms * n].reshape(n_terms, n)
    scores = work.scores[:components * n].reshape(components, n)
    best = work.best[:classes * n].reshape(classes, n)
    _standardise_kernel(x, mean, scale, z[:d], finite)
    if bank.full:
        z[d] = 1.0
        _full_terms_kernel(z, terms)
    else:
        _diagonal_terms_kernel(z[:d], terms)
    np.matmul(bank.weights, terms, out=scores)
    _shift_by_class_best_kernel(scores, bank.class_start, best)
    _exp_kernel(scores, work.powers[:components * n].reshape(components, n))
    _class_loglik_kernel(scores, bank.class_start, best, work.total[:classes * n].reshape(classes, n), loglik)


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
            # the shifted joints are ≤ 0, the compiled exp's range (NumPy's, scalar, took a tenth of the time)
            _exp_kernel(posteriors[rows], np.empty_like(posteriors[rows]))
            _normalise_rows_kernel(posteriors[rows], finite[rows])

    run_in_blocks(run, n, BLOCK_ROWS, threads)
    if decide:
        return Scores(finite, loglik, posteriors, best, familiarity)
    return Scores(finite, loglik, None, None, None)
