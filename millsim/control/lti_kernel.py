"""Compiled twins of the two figures :func:`millsim.control.pid.tune_pid` evaluates about 1300 times per
tuning: the ITAE of exact sampled step responses and the peak input sensitivity of one loop.

Each follows its numpy reference in :mod:`millsim.control.lti` step for step (the same Taylor
exponential, the same doubling of matrix powers, the same frequency grid and refinement), so the two
agree to rounding (``tests/control/test_lti_kernel.py``); compiled, one evaluation costs tens of
microseconds instead of the several hundred that numpy's per-call overhead takes on 7x7 matrices.
Plain IEEE arithmetic (no fast-math), numba's own disk cache: every compiled function is in this file,
and none calls code compiled elsewhere, so the cache's check of this file's source is enough.
"""

import math

import numba as nb
import numpy as np

_compiled = nb.njit(cache=True, error_model="numpy")


@_compiled
def _matmul(X, Y):
    """``X @ Y`` for small dense matrices."""
    out = np.zeros((X.shape[0], Y.shape[1]))
    for i in range(X.shape[0]):
        for k in range(X.shape[1]):
            x = X[i, k]
            for j in range(Y.shape[1]):
                out[i, j] += x * Y[k, j]
    return out


@_compiled
def expm(M, scaled_norm, terms):
    """``lti.expm``: scaling to ``||M / 2^s||_1 <= scaled_norm``, a ``terms``-term Taylor series, squaring."""
    n = M.shape[0]
    norm = 0.0
    for j in range(n):
        norm = max(norm, np.sum(np.abs(M[:, j])))
    squarings = max(0, int(math.ceil(math.log2(norm / scaled_norm)))) if norm > 0.0 else 0
    X = M / 2.0**squarings
    term = np.eye(n)
    result = term.copy()
    for k in range(1, terms + 1):
        term = _matmul(term, X) / k
        result = result + term
    for _ in range(squarings):
        result = _matmul(result, result)
    return result


@_compiled
def _powers(phi, rows, x0, m, n_blocks):
    """``I[rows] Phi^i`` (``i < m``, row ``i * len(rows) + r``) and ``Phi^(m j) x0[:, c]`` (``states[c, :, j]``),
    each stacked by doubling as ``lti.sampled_free_response`` stacks them."""
    n, n_rows, n_columns = phi.shape[0], len(rows), x0.shape[1]
    out_rows = np.zeros((m * n_rows, n))
    for r in range(n_rows):
        out_rows[r, rows[r]] = 1.0
    power, size = phi.copy(), n_rows
    while size < m * n_rows:
        out_rows[size : 2 * size] = _matmul(out_rows[:size], power)
        power, size = _matmul(power, power), 2 * size
    flat = np.zeros((n, n_blocks * n_columns))  # column j * n_columns + c, as in the reference
    flat[:, :n_columns] = x0
    size = n_columns
    while size < n_blocks * n_columns:
        width = min(size, n_blocks * n_columns - size)
        flat[:, size : size + width] = _matmul(power, flat[:, :width])
        power, size = _matmul(power, power), 2 * size
    states = np.empty((n_columns, n, n_blocks))
    for c in range(n_columns):
        for k in range(n):
            for j in range(n_blocks):
                states[c, k, j] = flat[k, j * n_columns + c]
    return out_rows, states


@_compiled
def weighted_abs_response(A, x0, rows, offset, dt_s, m, n_blocks, weights):
    """``sum_k weights[k] sum_{c, r} |x_c[rows[r]](k dt) + offset[c, r]|`` over ``k < len(weights)``, with
    ``x_c(k dt) = Phi^k x0[:, c]`` and ``Phi = expm(A dt)``: the samples of ``lti.sampled_free_response``
    (``k = m j + i``, ``m * n_blocks >= len(weights)``), reduced as they are formed."""
    n_rows, n_columns = len(rows), x0.shape[1]
    out_rows, states = _powers(expm(A * dt_s, 0.5, 16), rows, x0, m, n_blocks)
    per_sample = np.zeros(m * n_blocks)
    acc = np.empty(n_blocks)
    for i in range(m):
        for c in range(n_columns):
            for r in range(n_rows):
                acc[:] = 0.0
                for k in range(A.shape[0]):
                    coefficient = out_rows[i * n_rows + r, k]
                    for j in range(n_blocks):
                        acc[j] += coefficient * states[c, k, j]
                for j in range(n_blocks):
                    per_sample[j * m + i] += abs(acc[j] + offset[c, r])
    total = 0.0
    for k in range(len(weights)):
        total += weights[k] * per_sample[k]
    return total


@_compiled
def _sensitivity(mu, lam, omega):
    """``|S(j w)| = prod |j w - mu_k| / |j w - lam_k|``, from squared moduli."""
    ratio = 1.0
    for k in range(len(mu)):
        num = mu[k].real ** 2 + (omega - mu[k].imag) ** 2
        den = lam[k].real ** 2 + (omega - lam[k].imag) ** 2
        ratio *= num / den
    return math.sqrt(ratio)


@_compiled
def _largest_interior_peaks(s, count):
    """Indices of up to ``count`` interior local maxima of ``s`` (``>=`` both neighbours), largest first."""
    is_peak = np.zeros(len(s), dtype=np.bool_)
    for i in range(1, len(s) - 1):
        is_peak[i] = s[i] >= s[i - 1] and s[i] >= s[i + 1]
    peaks = np.empty(count, dtype=np.int64)
    found = 0
    for _ in range(count):
        best = -1
        for i in range(len(s)):
            if is_peak[i] and (best < 0 or s[i] > s[best]):
                best = i
        if best < 0:
            break
        peaks[found], found = best, found + 1
        is_peak[best] = False
    return peaks[:found]


@_compiled
def sensitivity_peak(mu, lam, log_grid, grid, unit, n_peaks, n_levels):
    """``lti.input_sensitivity_peak`` from the poles: ``mu`` of the loop-``j``-closed matrix and ``lam`` of
    ``A + B K``; the largest ``|S|`` on ``grid`` (``10**log_grid``), refined ``n_levels`` times on the
    points ``unit`` around the ``n_peaks`` largest interior grid peaks."""
    s = np.empty(len(grid))
    for q in range(len(grid)):
        s[q] = _sensitivity(mu, lam, grid[q])
    best = s.max()
    for p in _largest_interior_peaks(s, n_peaks):
        lo, hi = log_grid[p - 1], log_grid[p + 1]
        for _ in range(n_levels):
            top, at = -1.0, 0
            for q in range(len(unit)):
                value = _sensitivity(mu, lam, 10.0 ** (lo + (hi - lo) * unit[q]))
                if value > top:
                    top, at = value, q
            best = max(best, top)
            lo, hi = (
                lo + (hi - lo) * unit[max(at - 1, 0)],
                lo + (hi - lo) * unit[min(at + 1, len(unit) - 1)],
            )
    return best
