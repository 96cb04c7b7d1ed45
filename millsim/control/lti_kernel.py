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
_LN10 = math.log(10.0)


@_compiled
def _matmul(X, Y):
    """``X @ Y`` for small dense matrices, each entry summed over ``k`` in order."""
    out = np.empty((X.shape[0], Y.shape[1]))
    for i in range(X.shape[0]):
        for j in range(Y.shape[1]):
            total = 0.0
            for k in range(X.shape[1]):
                total += X[i, k] * Y[k, j]
            out[i, j] = total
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
        term = _matmul(term, X)
        for i in range(n):
            for j in range(n):
                term[i, j] /= k
                result[i, j] += term[i, j]
    for _ in range(squarings):
        result = _matmul(result, result)
    return result


@_compiled
def _powers(phi, rows, x0, m, n_blocks):
    """``(I[rows] Phi^i)[r, k]`` as ``out_rows[r, k, i]`` (``i < m``) and ``Phi^(m j) x0[:, c]`` as ``states[c, :, j]``
    (``j < n_blocks``), each stacked by doubling as ``lti.sampled_free_response`` stacks them."""
    n, n_rows, n_columns = phi.shape[0], len(rows), x0.shape[1]
    by_power = np.zeros((n_rows, m, n))  # built along the powers, each row contiguous
    for r in range(n_rows):
        by_power[r, 0, rows[r]] = 1.0
    power, size = phi.copy(), 1
    while size < m:
        for r in range(n_rows):
            for a in range(size):
                for j in range(n):
                    total = 0.0
                    for k in range(n):
                        total += by_power[r, a, k] * power[k, j]
                    by_power[r, size + a, j] = total
        power, size = _matmul(power, power), 2 * size
    by_block = np.empty((n_columns, n_blocks, n))
    by_block[:, 0, :] = x0.T
    size = 1
    while size < n_blocks:
        for c in range(n_columns):
            for j in range(min(size, n_blocks - size)):
                for i in range(n):
                    total = 0.0
                    for k in range(n):
                        total += power[i, k] * by_block[c, j, k]
                    by_block[c, size + j, i] = total
        if 2 * size < n_blocks:  # the last square would go unused
            power = _matmul(power, power)
        size *= 2
    return np.ascontiguousarray(by_power.transpose(0, 2, 1)), np.ascontiguousarray(by_block.transpose(0, 2, 1))


@_compiled
def weighted_abs_response(A, x0, rows, offset, dt_s, weights):
    """``sum_k weights[k] sum_{c, r} |x_c[rows[r]](k dt) + offset[c, r]|`` with ``x_c(k dt) = Phi^k x0[:, c]`` and
    ``Phi = expm(A dt)``: the samples of ``lti.sampled_free_response`` (``k = m j + i`` for ``weights`` of shape
    ``(n_blocks, m)``, ``weights[j, i]`` that of sample ``k``, zero past the last), reduced as they are formed."""
    n, n_rows, n_columns = A.shape[0], len(rows), x0.shape[1]
    n_blocks, m = weights.shape
    out_rows, states = _powers(expm(A * dt_s, 0.5, 16), rows, x0, m, n_blocks)
    by_lane = np.zeros(m)  # partial sums over the blocks j, one per i
    per_sample = np.empty(m)
    response = np.empty(m)
    for j in range(n_blocks):
        per_sample[:] = 0.0
        for c in range(n_columns):
            for r in range(n_rows):
                rows_r, state = out_rows[r], states[c, 0, j]
                for i in range(m):
                    response[i] = rows_r[0, i] * state
                for k in range(1, n):
                    row_k, state = rows_r[k], states[c, k, j]
                    for i in range(m):
                        response[i] += row_k[i] * state
                for i in range(m):
                    per_sample[i] += abs(response[i] + offset[c, r])
        for i in range(m):
            by_lane[i] += weights[j, i] * per_sample[i]
    return by_lane.sum()


@_compiled
def step_itae(Acl, B, K_on_error, E, F, rows, D, dt_s, weights):
    """``weighted_abs_response`` of the errors ``x[rows] - D r`` after unit steps ``r`` of ``x' = Acl x + (F - B
    K_on_error E) r`` from ``x = 0``: the free response from ``-x_ss`` shifted by ``x_ss[rows] - D``."""
    x_ss = -np.linalg.solve(Acl, F - _matmul(B, _matmul(K_on_error, E)))
    offset = np.empty((x_ss.shape[1], len(rows)))
    for c in range(x_ss.shape[1]):
        for r in range(len(rows)):
            offset[c, r] = x_ss[rows[r], c] - D[r, c]
    return weighted_abs_response(Acl, -x_ss, rows, offset, dt_s, weights)


@_compiled
def closed_loops(A, B, K, inputs):
    """``A + B K`` and, for each input ``i`` of ``inputs``, ``A + B[:, j] K[j]`` (``j = 1 - i``), stacked; each
    entry summed in numpy's order (``A + (B @ K)``)."""
    n = A.shape[0]
    loops = np.empty((1 + len(inputs), n, n))
    for a in range(n):
        for b in range(n):
            loops[0, a, b] = A[a, b] + (B[a, 0] * K[0, b] + B[a, 1] * K[1, b])
            for q in range(len(inputs)):
                j = 1 - inputs[q]
                loops[1 + q, a, b] = A[a, b] + B[a, j] * K[j, b]
    return loops


@_compiled
def _sensitivity(mu, lam, omegas, out):
    """``out[q] = |S(j w_q)| = prod |j w_q - mu_k| / prod |j w_q - lam_k|`` (from squared moduli, pole by pole)."""
    den = np.ones(len(omegas))
    out[:] = 1.0
    for k in range(len(mu)):
        mu_re2, mu_im, lam_re2, lam_im = mu[k].real ** 2, mu[k].imag, lam[k].real ** 2, lam[k].imag
        for q in range(len(omegas)):
            out[q] *= mu_re2 + (omegas[q] - mu_im) ** 2
            den[q] *= lam_re2 + (omegas[q] - lam_im) ** 2
    for q in range(len(omegas)):
        out[q] = math.sqrt(out[q] / den[q])


@_compiled
def _largest_interior_peaks(s, count):
    """Indices of up to ``count`` interior local maxima of ``s`` (``>=`` both neighbours), largest first."""
    peaks = np.empty(len(s), dtype=np.int64)
    found = 0
    for i in range(1, len(s) - 1):
        if s[i] >= s[i - 1] and s[i] >= s[i + 1]:
            peaks[found], found = i, found + 1
    for a in range(min(count, found)):  # selection: the largest remaining first
        best = a
        for b in range(a + 1, found):
            if s[peaks[b]] > s[peaks[best]]:
                best = b
        peaks[a], peaks[best] = peaks[best], peaks[a]
    return peaks[: min(count, found)]


@_compiled
def sensitivity_peaks(mus, lam, log_grid, grid, unit, n_peaks, n_levels):
    """``lti.input_sensitivity_peak`` from the poles, for each row of ``mus`` (the eigenvalues of the matrix with
    loop ``j`` closed) and ``lam`` (those of ``A + B K``): the largest ``|S|`` on ``grid`` (``10**log_grid``),
    refined ``n_levels`` times on the points ``unit`` around the ``n_peaks`` largest interior grid peaks."""
    peaks_out = np.empty(mus.shape[0])
    s, local, log_w, w = np.empty(len(grid)), np.empty(len(unit)), np.empty(len(unit)), np.empty(len(unit))
    for row in range(mus.shape[0]):
        mu = mus[row]
        _sensitivity(mu, lam, grid, s)
        best = s.max()
        for p in _largest_interior_peaks(s, n_peaks):
            lo, hi = log_grid[p - 1], log_grid[p + 1]
            for _ in range(n_levels):
                for q in range(len(unit)):
                    log_w[q] = lo + (hi - lo) * unit[q]
                    w[q] = math.exp(_LN10 * log_w[q])  # 10**x within 2e-15, at half the cost of pow
                _sensitivity(mu, lam, w, local)
                at = np.argmax(local)
                best = max(best, local[at])
                lo, hi = log_w[max(at - 1, 0)], log_w[min(at + 1, len(unit) - 1)]
        peaks_out[row] = best
    return peaks_out
