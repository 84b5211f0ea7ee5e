"""High-precision reference values for the benchmark, computed with mpmath (80 digits).

Independent of the Rust code: the integrals come from mpmath's lower incomplete gamma
function, and k1, k2, k3 from the textbook form of the scalar discounted Riccati equation,
whose cancellations are harmless at this precision.
"""

from __future__ import annotations

import mpmath as mp

mp.mp.dps = 80


def integrals(dt: float, gamma: float) -> tuple[mp.mpf, mp.mpf, mp.mpf]:
    """I_k = Int_0^dt tau^k gamma^tau dtau = c^-(k+1) * lowergamma(k+1, c dt), c = -ln gamma."""
    h = mp.mpf(dt)
    c = -mp.log(mp.mpf(gamma))
    if c == 0:
        return h, h**2 / 2, h**3 / 3
    return tuple(mp.gammainc(k + 1, 0, c * h) / c ** (k + 1) for k in range(3))  # type: ignore[return-value]


def reward(x: float, u: float, dt: float, gamma: float) -> mp.mpf:
    """R_dt(x, u) of eq. 18, from the integrals."""
    i0, i1, i2 = integrals(dt, gamma)
    x, u = mp.mpf(x), mp.mpf(u)
    return -(i0 * x**2 + 2 * i1 * x * u + (i0 + i2) * u**2)


def solution(dt: float, gamma: float) -> tuple[mp.mpf, mp.mpf, mp.mpf]:
    """(k1, k2, k3) from g dt^2 k2^2 + B k2 - C = 0 (notes, section 3)."""
    c = -mp.log(mp.mpf(gamma))
    if dt == 0:
        k = (-c + mp.sqrt(c**2 + 4)) / 2
        return k, k, mp.mpf(1)
    h = mp.mpf(dt)
    i0, i1, i2 = integrals(dt, gamma)
    g = mp.exp(-c * h)
    r = i0 + i2
    a = g * h**2
    b = r * (1 - g) + g * h * (2 * i1 - h * i0)
    cc = i0 * r - i1**2
    k2 = (-b + mp.sqrt(b**2 + 4 * a * cc)) / (2 * a)
    k1 = (i1 + g * h * k2) / (r + g * h**2 * k2)
    k3 = (r + g * k2 * h**2) / h
    return k1, k2, k3
