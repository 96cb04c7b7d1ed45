"""The kernel's sine and cosine against numpy's."""

import numpy as np

from millsim.sim import trig


def test_sincos_is_accurate_to_a_few_ulp():
    x = np.concatenate((np.linspace(-20.0, 20.0, 4001), [0.0, 1e-300, -np.pi / 4, np.pi / 2, 3 * np.pi]))
    s, c = np.array([trig.sincos(v) for v in x]).T
    tolerance = 4e-16 * np.maximum(1.0, np.abs(x))  # the reduction's error grows with |x|
    assert np.all(np.abs(s - np.sin(x)) <= tolerance) and np.all(np.abs(c - np.cos(x)) <= tolerance)
    assert np.isnan(trig.sincos(np.nan)[1]) and np.isnan(trig.sincos(np.inf)[0])


def test_neutral_angle_cosine_is_exact_inside_pi_over_4_and_nan_beyond():
    x = np.linspace(-np.pi / 4, np.pi / 4, 20001)
    c = np.array([trig.cos_neutral(v) for v in x])
    assert np.all(np.abs(c - np.cos(x)) <= np.spacing(np.cos(x)))  # within 1 ulp
    assert all(np.isnan(trig.cos_neutral(v)) for v in (0.79, -0.79, 3.0, np.nan))


def test_rotated_sine_and_cosine_are_exact_for_a_looper_step_and_nan_beyond():
    theta = np.linspace(-1.5, 1.5, 301)[:, None]
    delta = np.concatenate((np.linspace(-trig.DELTA_MAX, trig.DELTA_MAX, 201), [1e-9, -1e-12]))[None, :]
    s, c = np.vectorize(lambda t, dt: trig.rotate(np.sin(t), np.cos(t), dt))(theta, delta)
    assert np.max(np.abs(s - np.sin(theta + delta))) <= 4e-16 and np.max(np.abs(c - np.cos(theta + delta))) <= 4e-16
    assert all(np.isnan(trig.rotate(0.5, 0.8, v)).all() for v in (0.13, -0.2, np.nan))
