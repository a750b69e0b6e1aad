"""The reduced coefficients of Eq. 12, computed once from a vehicle.

Eq. 10 is linear in the accelerations (u', v', r'). Its surge row decouples; its sway
and yaw rows form the 2x2 system

    [[1, E], [F, 1]] [v', r']^T = [sway forces/(m + a22), yaw moments/(Izz + a66)]^T

whose solution, with the Coriolis, Munk and drag terms collected, is Eq. 11 with the
coefficients below. `1 - E F` is the determinant of that system.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx

from .vehicle import Vehicle

__all__ = ["Coefficients", "reduced_coefficients"]


class Coefficients(eqx.Module):
    """The coefficients of Eq. 11 (Eq. 12 names), with the thrust's divisor.

    `u' = A v r + D r^2 + alpha u|u| + T'`, `v' = G u v + H u r + K v|v| + M r|r|`,
    `r' = I u v + J u r + L v|v| + N r|r|`, with `T' = T * inv_m11`,
    `inv_m11 = 1/(m + a11)`. The intermediate `B`, `C`, `E`, `F` are kept for
    inspection.
    """

    A: Any
    D: Any
    alpha: Any
    inv_m11: Any
    B: Any
    C: Any
    E: Any
    F: Any
    G: Any
    H: Any
    I: Any  # noqa: E741 - the paper's name
    J: Any
    K: Any
    L: Any
    M: Any
    N: Any


@eqx.filter_jit
def reduced_coefficients(vehicle: Vehicle) -> Coefficients:
    """Eq. 12: the reduced coefficients of the horizontal-plane equations from a vehicle.

    Pure and differentiable in every field of `vehicle`; works on a batched vehicle
    (leaves with a leading axis) elementwise. Jitted (inside a traced function it is
    inlined): called eagerly, its few dozen scalar operations would each be dispatched on
    their own (2.3 ms against 0.18 ms a call here).
    """
    h = vehicle.hull
    m11 = h.m + h.a11
    m22 = h.m + h.a22
    i66 = h.Izz + h.a66
    mxg = h.m * h.xg + h.a26

    A = m22 / m11
    D = mxg / m11
    alpha = vehicle.Xuu / m11
    B = -1.0 / A
    C = -(h.a22 - h.a11) / i66
    E = mxg / m22
    F = mxg / i66
    b1, b2, b3, b4 = (vehicle.Yvv / m22, vehicle.Yrr / m22, vehicle.Yuv / m22, vehicle.Yur / m22)
    g1, g2, g3, g4 = (vehicle.Nvv / i66, vehicle.Nrr / i66, vehicle.Nuv / i66, vehicle.Nur / i66)
    det = 1.0 - E * F
    return Coefficients(
        A=A,
        D=D,
        alpha=alpha,
        inv_m11=1.0 / m11,
        B=B,
        C=C,
        E=E,
        F=F,
        G=(b3 - E * (C + g3)) / det,
        H=(b4 + B - E * (g4 - F)) / det,
        I=(C + g3 - F * b3) / det,
        J=(g4 - F - F * (B + b4)) / det,
        K=(b1 - E * g1) / det,
        M=(b2 - E * g2) / det,
        L=(g1 - F * b1) / det,
        N=(g2 - F * b2) / det,
    )
