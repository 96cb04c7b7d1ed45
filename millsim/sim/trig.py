"""Sine and cosine the way the kernel's SIMD loops can take them.

numba has no SVML with this llvmlite, and a call into libm stops LLVM from vectorising a loop, so the
kernel computes sin and cos itself: the fdlibm polynomial kernels after a Cody-Waite reduction
(``sincos``). The neutral angle of the slip model, always well inside pi/4, needs only the cosine kernel
(``cos_neutral``); within a Runge-Kutta step the looper angle moves by a small increment, so the later
stages turn the step's sine and cosine by it (``rotate``) instead of evaluating them again.
"""

import math

import numpy as np

from millsim.sim.jit import compiled

_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11

DELTA_MAX = 0.125  # rad, the largest angle increment ``rotate`` takes within one step


@compiled(inline=True)
def sincos(x):
    """(sin x, cos x) to about 1 ulp for |x| < 1e5: fdlibm's kernels after a 3-part Cody-Waite reduction."""
    k = np.rint(x * 0.63661977236758134308)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    sin_r = r + z * r * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    half_z = 0.5 * z
    w = 1.0 - half_z
    cos_r = w + (((1.0 - w) - half_z) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))))
    quadrant = k - 4.0 * np.floor(0.25 * k)
    odd = quadrant == 1.0 or quadrant == 3.0
    s = cos_r if odd else sin_r
    c = sin_r if odd else cos_r
    s = -s if quadrant >= 2.0 else s
    c = -c if quadrant == 1.0 or quadrant == 2.0 else c
    return s, c


@compiled(inline=True)
def cos_neutral(phi):
    """cos of a neutral angle: fdlibm's kernel, exact to about 1 ulp for |phi| <= pi/4 with no argument
    reduction. A neutral point lies inside the bite angle (a few degrees); beyond pi/4 the slip model
    does not hold and the result is NaN, so the run stops as diverged instead of rolling on nonsense."""
    z = phi * phi
    half_z = 0.5 * z
    w = 1.0 - half_z
    c = w + (((1.0 - w) - half_z) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))))
    return c if z <= 0.6168502750680849 else math.nan  # (pi/4)^2


@compiled(inline=True)
def rotate(s0, c0, delta):
    """(sin, cos) of theta + delta from s0 = sin(theta) and c0 = cos(theta): angle addition, with Taylor
    sums of sin(delta) and cos(delta) - 1 truncated below 3e-18 for |delta| <= DELTA_MAX. An angle
    that moves more than that within a step (over 100 rad/s at 1 ms) is no looper; NaN, so the run stops
    as diverged."""
    z = delta * delta
    sin_d = delta * (1.0 + z * (-1.0 / 6.0 + z * (1.0 / 120.0 + z * (-1.0 / 5040.0 + z * (1.0 / 362880.0)))))
    cos_d_1 = z * (-0.5 + z * (1.0 / 24.0 + z * (-1.0 / 720.0 + z * (1.0 / 40320.0 + z * (-1.0 / 3628800.0)))))
    s = s0 + (s0 * cos_d_1 + c0 * sin_d)
    c = c0 + (c0 * cos_d_1 - s0 * sin_d)
    ok = abs(delta) <= DELTA_MAX
    return (s if ok else math.nan), (c if ok else math.nan)
