"""Synthetic logged runs for the identification tests, made without remus_jax: Eq. 10 with
the rudder (tests/reference.py `fin_rates`, its mass matrix solved by numpy) and Eq. 16 with
a steady current, integrated by scipy from sample to sample.

The zig-zag is a digital one: at each sample the controller reads the heading and picks
the rudder's target (+-amplitude, switched where the heading passes +-switch), and the
rudder moves linearly to the next sample's angle (at most `rudder_rate` per second). So the
rudder is piecewise linear between the samples, exactly what a log sampled at those times
describes.
"""

import math

import numpy as np
from scipy.integrate import solve_ivp

from reference import fin_rates, totals

#: The channels' noise of a REMUS's navigation (SI units): position, heading, DVL, yaw rate.
NOISE = dict(x=0.05, y=0.05, psi=math.radians(0.2), u=0.01, v=0.01, r=math.radians(0.2))


def true_params(changes=None):
    """The CFD totals with the sway-yaw four changed (default +15 %, -12 %, +12 %, -15 %)."""
    p = totals("cfd")
    for k, f in (changes or {"Yuv": 1.15, "Nuv": 0.88, "Yur": 1.12, "Nur": 0.85}).items():
        p[k] = p[k] * f
    return p


def _rates(y, p, T, dr, current):
    ur, vr, r, _, _, psi = y
    du = fin_rates((ur, vr, r), p, T, dr)
    c, s = math.cos(psi), math.sin(psi)
    return np.array([*du, ur * c - vr * s + current[0], ur * s + vr * c + current[1], r])


def zigzag(p, *, duration=60.0, rate=10.0, amplitude_deg=13.6, switch_deg=20.0, rudder_rate_deg=None,
           current=(0.0, 0.0), speed=1.5, rudder_deg=None, y0=None, rtol=1e-12):
    """The true samples of a digital zig-zag: dict of t, x, y, psi, u, v (over ground, body
    frame), r, rudder_deg (numpy arrays), from straight running at `speed` along x (or
    from the state `y0`, relative to the water). With `rudder_deg` (one angle per
    sample) that schedule is played instead of the controller's."""
    T = -p["Xuu"] * speed**2
    dt = 1.0 / rate
    n = int(round(duration * rate)) + 1
    t = np.arange(n) * dt
    amp, switch = math.radians(amplitude_deg), math.radians(switch_deg)
    step = math.inf if rudder_rate_deg is None else math.radians(rudder_rate_deg) * dt
    y = np.array([speed, 0.0, 0.0, 0.0, 0.0, 0.0] if y0 is None else y0, dtype=float)
    ys, drs = [y], [0.0 if rudder_deg is None else math.radians(rudder_deg[0])]
    target = amp  # a positive rudder turns the heading negative (docs/theory.md)
    for k in range(n - 1):
        psi = y[5]
        if target > 0 and psi < -switch:
            target = -amp
        elif target < 0 and psi > switch:
            target = amp
        d0 = drs[-1]
        d1 = d0 + max(-step, min(step, target - d0)) if rudder_deg is None else math.radians(rudder_deg[k + 1])
        rud = lambda s, d0=d0, d1=d1, t0=t[k]: d0 + (d1 - d0) * (s - t0) / dt  # noqa: E731
        sol = solve_ivp(lambda s, yy: _rates(yy, p, T, rud(s), current), (t[k], t[k + 1]), y, method="DOP853",
                        rtol=rtol, atol=rtol)
        y = sol.y[:, -1]
        ys.append(y)
        drs.append(d1)
    ys = np.array(ys)
    psi = ys[:, 5]
    c, s = np.cos(psi), np.sin(psi)
    uc, vc = current[0] * c + current[1] * s, -current[0] * s + current[1] * c
    return dict(t=t, x=ys[:, 3], y=ys[:, 4], psi=psi, u=ys[:, 0] + uc, v=ys[:, 1] + vc, r=ys[:, 2],
                rudder_deg=np.degrees(np.array(drs)))


def noisy(run, seed, noise=NOISE):
    """`run` with seeded Gaussian noise of `noise` on every measured channel."""
    rng = np.random.default_rng(seed)
    out = dict(run)
    for k, s in noise.items():
        out[k] = run[k] + s * rng.standard_normal(run[k].shape)
    return out
