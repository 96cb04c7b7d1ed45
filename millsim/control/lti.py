"""Linear time-invariant tools for tuning on a nominal model: the matrix exponential, exact sampled
responses, and the peak input sensitivity of one loop of a state feedback.

numpy only: ``expm`` says why scipy's routine is not used here. These are the readable references: the
tuning evaluates compiled twins of ``expm``, ``sampled_free_response`` and ``input_sensitivity_peak``
(:mod:`millsim.control.lti_kernel`), tested against them.
"""

import numpy as np

_EXPM_SCALED_NORM = 0.5
_EXPM_TERMS = 16

# Ms: 601 log-spaced frequencies from 1e-2 to 1e4 rad/s, refined twice on 41-point grids around the
# four largest grid peaks
MS_LOG_GRID = np.linspace(-2.0, 4.0, 601)  # log10 rad/s
MS_GRID = 10.0**MS_LOG_GRID
MS_PEAKS_REFINED = 4
MS_REFINE_LEVELS = 2
MS_REFINE_POINTS = 41
MS_UNIT = np.linspace(0.0, 1.0, MS_REFINE_POINTS)


def expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a 16-term Taylor series (numpy only).

    After scaling to ``||M / 2^s||_1 <= 1/2`` the truncation error is below 1e-17, so the result
    agrees with ``scipy.linalg.expm`` to rounding. It is used instead of scipy's because that
    routes through scipy's own OpenBLAS, whose thread pool contends with numpy's: on a busy
    two-core machine one 7x7 call was measured at 15 ms against 0.05 ms here.

    >>> round(float(expm(np.array([[np.log(2.0)]]))[0, 0]), 12)
    2.0
    """
    norm = float(np.abs(M).sum(axis=0).max())
    squarings = max(0, int(np.ceil(np.log2(norm / _EXPM_SCALED_NORM)))) if norm > 0.0 else 0
    X = M / 2.0**squarings
    term = np.eye(M.shape[0])
    result = term.copy()
    for k in range(1, _EXPM_TERMS + 1):
        term = term @ X / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def sampled_free_response(A: np.ndarray, x0: np.ndarray, rows: np.ndarray, n_samples: int, dt_s: float) -> np.ndarray:
    """Exact samples ``x[rows](k dt)`` of ``x' = A x`` from every column of ``x0``, ``k = 0 .. n_samples - 1``.

    ``x(k dt) = Phi^k x0`` with ``Phi = expm(A dt)``. Writing ``k = m j + i``, the rows ``I[rows] Phi^i``
    (``i < m``) and the block states ``Phi^(m j) x0`` are each stacked by doubling, and one product gives
    every sample.

    Returns
    -------
    numpy.ndarray
        Shape (n_samples, n_columns, len(rows)).

    >>> y = sampled_free_response(np.array([[-1.0]]), np.array([[1.0]]), np.array([0]), 3, np.log(2.0))
    >>> y[:, 0, 0].round(12).tolist()
    [1.0, 0.5, 0.25]
    """
    n, n_columns, n_rows = A.shape[0], x0.shape[1], len(rows)
    m = 1 << int(np.ceil(0.5 * np.log2(n_samples)))
    n_blocks = -(-n_samples // m)
    out_rows, power = np.eye(n)[rows], expm(A * dt_s)
    while out_rows.shape[0] < m * n_rows:
        out_rows, power = np.concatenate([out_rows, out_rows @ power]), power @ power
    states = x0
    while states.shape[1] < n_blocks * n_columns:
        states, power = np.concatenate([states, power @ states], axis=1), power @ power
    samples = (out_rows @ states[:, : n_blocks * n_columns]).reshape(m, n_rows, n_blocks, n_columns)
    return samples.transpose(2, 0, 3, 1).reshape(m * n_blocks, n_columns, n_rows)[:n_samples]


def _sensitivity(mu: np.ndarray, lam: np.ndarray, omegas: np.ndarray) -> np.ndarray:
    """``|S(j w)| = prod |j w - mu_k| / |j w - lam_k|`` on an array of frequencies."""
    s = 1j * np.asarray(omegas)[:, None]
    return np.abs(np.prod((s - mu[None, :]) / (s - lam[None, :]), axis=1))


def input_sensitivity_peak(A: np.ndarray, B: np.ndarray, K: np.ndarray, i: int, poles: np.ndarray) -> float:
    """Ms at plant input ``i`` of ``u = K x`` on ``x' = A x + B u`` (two inputs), the other loop closed.

    With ``L_i = -K_i (sI - A_j)^-1 B_i`` and ``A_j = A + B_j K_j`` (loop ``j`` closed), the determinant
    identity ``1 + L_i = det(sI - A - B K) / det(sI - A_j)`` gives ``S_i = 1 / (1 + L_i)`` as a ratio of
    pole products (``poles`` are those of ``A + B K``). The peak is found on a log grid and refined
    locally around the largest grid peaks.
    """
    j = 1 - i
    mu = np.linalg.eigvals(A + np.outer(B[:, j], K[j]))
    s = _sensitivity(mu, poles, MS_GRID)
    best = float(s.max())
    interior = np.flatnonzero((s[1:-1] >= s[:-2]) & (s[1:-1] >= s[2:])) + 1
    peaks = interior[np.argsort(s[interior])[::-1][:MS_PEAKS_REFINED]]
    lo, hi = MS_LOG_GRID[peaks - 1], MS_LOG_GRID[peaks + 1]
    for _ in range(MS_REFINE_LEVELS):
        grid = lo[:, None] + (hi - lo)[:, None] * MS_UNIT[None, :]
        local = _sensitivity(mu, poles, 10.0 ** grid.ravel()).reshape(grid.shape)
        best = max(best, float(local.max(initial=0.0)))
        m = np.argmax(local, axis=1)
        rows = np.arange(len(m))
        lo = grid[rows, np.maximum(m - 1, 0)]
        hi = grid[rows, np.minimum(m + 1, MS_REFINE_POINTS - 1)]
    return best
