"""Hysteretic storeys: the restoring force of storey i as a function of its drift history (numpy only).

The storey force of storey i acts on the inter-storey drift δ_i = d_i − d_{i−1} (between floors i−1 and i;
floor 0 is the ground). It replaces the linear storey spring k_i δ_i of the shear building; the storey's
initial (elastic) stiffness is that k_i, read from K. Damping stays viscous (C).

Two laws, each declared per storey in :class:`~dobc_mj.model.structure.Structure` (``hysteresis=``):

* :class:`Bilinear` — elasto-plastic with kinematic hardening: initial stiffness k, yield force F_y, post-yield
  stiffness α k. Written as a linear spring α k in parallel with an elastic–perfectly-plastic spring (1 − α) k
  whose slip starts at the yield drift δ_y = F_y / k::

      F = α k δ + (1 − α) k (δ − δ_p),   |δ − δ_p| ≤ δ_y,   δ̇_p ≠ 0 only on the yield surface.

* :class:`BoucWen` — smooth hysteresis (Bouc 1967; Wen 1976) with a dimensionless state z::

      F = α k δ + (1 − α) F_y z
      ż = (A δ̇ − β |δ̇| |z|^{n−1} z − γ δ̇ |z|^n) / δ_y,   δ_y = F_y / k.

  With A = 1 and β + γ = 1 the state saturates at |z| = 1, so F_y is the strength of the hysteretic part
  plus the hardening α k δ, as for the bilinear model (they coincide as n → ∞ with β = γ = 1/2).

The functions below evaluate both laws along a prescribed drift path (the quasi-static loops of textbooks);
MuJoCo integrates the same laws with the structure (:mod:`dobc_mj.physics.hysteresis`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "Bilinear",
    "BoucWen",
    "HYSTERESIS_TYPES",
    "check_hysteresis",
    "bilinear_path",
    "boucwen_skeleton",
    "boucwen_path",
]


def _finite(name: str, field: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {field} must be a number, got {value!r}") from None
    if not np.isfinite(v):
        raise ValueError(f"{name}: {field} must be finite, got {v}")
    return v


@dataclass(frozen=True)
class Bilinear:
    """Elasto-plastic storey with kinematic hardening.

    Parameters
    ----------
    yield_force : float, N
        F_y > 0: storey shear at first yield (yield drift δ_y = F_y / k_i).
    hardening_ratio : float
        α ∈ [0, 1): post-yield stiffness over the initial stiffness (0: elastic–perfectly plastic).
    """

    yield_force: float
    hardening_ratio: float = 0.0

    kind = "bilinear"

    def validate(self, where: str = "storey") -> None:
        """Raise ``ValueError`` naming ``where`` and the field when a parameter is out of range."""
        fy = _finite(where, "yield_force", self.yield_force)
        a = _finite(where, "hardening_ratio", self.hardening_ratio)
        if not fy > 0:
            raise ValueError(f"{where}: yield_force must be > 0 N, got {fy:g}")
        if not 0 <= a < 1:
            raise ValueError(f"{where}: hardening_ratio must be in [0, 1), got {a:g}")

    def scaled(self, strength: float) -> "Bilinear":
        """The same law with the yield force scaled by ``strength`` (stiffness scaling keeps δ_y)."""
        return Bilinear(self.yield_force * strength, self.hardening_ratio)


@dataclass(frozen=True)
class BoucWen:
    """Bouc–Wen storey.

    Parameters
    ----------
    yield_force : float, N
        F_y > 0; the yield drift is δ_y = F_y / k_i.
    post_yield_ratio : float
        α ∈ [0, 1): the share of the initial stiffness that stays linear.
    A, beta, gamma : float
        Shape parameters (A > 0, β + γ > 0 so that z stays bounded on loading; β ≥ |γ| for a dissipative loop).
        Default A = 1, β = γ = 1/2: |z| ≤ 1, softening loops. β = 0 gives a smooth nonlinear-elastic law (no
        |δ̇| term: used to show the integrator's full order).
    n : float
        Sharpness n ≥ 1 (large n: close to bilinear).
    """

    yield_force: float
    post_yield_ratio: float = 0.0
    A: float = 1.0
    beta: float = 0.5
    gamma: float = 0.5
    n: float = 2.0

    kind = "bouc-wen"

    def validate(self, where: str = "storey") -> None:
        """Raise ``ValueError`` naming ``where`` and the field when a parameter is out of range."""
        fy = _finite(where, "yield_force", self.yield_force)
        a = _finite(where, "post_yield_ratio", self.post_yield_ratio)
        A = _finite(where, "A", self.A)
        b = _finite(where, "beta", self.beta)
        g = _finite(where, "gamma", self.gamma)
        n = _finite(where, "n", self.n)
        if not fy > 0:
            raise ValueError(f"{where}: yield_force must be > 0 N, got {fy:g}")
        if not 0 <= a < 1:
            raise ValueError(f"{where}: post_yield_ratio must be in [0, 1), got {a:g}")
        if not A > 0:
            raise ValueError(f"{where}: A must be > 0, got {A:g}")
        if not n >= 1:
            raise ValueError(f"{where}: n must be >= 1, got {n:g}")
        if not b + g > 0:
            raise ValueError(f"{where}: beta + gamma must be > 0 (bounded z), got {b + g:g}")

    @property
    def hardening_ratio(self) -> float:
        """α, named as for :class:`Bilinear`."""
        return self.post_yield_ratio

    @property
    def z_max(self) -> float:
        """Saturation value of z, (A / (β + γ))^{1/n}."""
        return (self.A / (self.beta + self.gamma)) ** (1.0 / self.n)

    def z_rate(self, z, delta_dot, delta_y: float):
        """ż (1/s) for state z and drift rate δ̇ (m/s)."""
        z = np.asarray(z, float)
        v = np.asarray(delta_dot, float)
        az = np.abs(z)
        return (self.A * v - self.beta * np.abs(v) * az ** (self.n - 1) * z - self.gamma * v * az**self.n) / delta_y

    def scaled(self, strength: float) -> "BoucWen":
        return BoucWen(self.yield_force * strength, self.post_yield_ratio, self.A, self.beta, self.gamma, self.n)


#: The hysteresis laws by name (``kind``), for specs written as data.
HYSTERESIS_TYPES = {"bilinear": Bilinear, "bouc-wen": BoucWen}


def check_hysteresis(models, n: int) -> tuple | None:
    """Validate a per-storey declaration; return it as an n-tuple (None entries = linear storeys) or None.

    Parameters
    ----------
    models : sequence of (Bilinear | BoucWen | None), or one model for every storey, or None
    n : int
        Number of storeys.
    """
    if models is None:
        return None
    if isinstance(models, (Bilinear, BoucWen)):
        models = (models,) * n
    models = tuple(models)
    if len(models) != n:
        raise ValueError(f"hysteresis must give one model (or None) per storey: {n} storeys, got {len(models)}")
    for i, h in enumerate(models):
        if h is None:
            continue
        if not isinstance(h, (Bilinear, BoucWen)):
            raise ValueError(f"hysteresis of storey {i + 1} must be Bilinear, BoucWen or None, got {type(h).__name__}")
        h.validate(f"hysteresis of storey {i + 1}")
    return None if all(h is None for h in models) else models


def bilinear_path(delta, k: float, model: Bilinear, delta_p0: float = 0.0):
    """Storey force along a drift path by the exact return map (the bilinear loop).

    Parameters
    ----------
    delta : (N,) array_like, m
        Drift samples (the loop is exact at the samples: the law is rate independent).
    k : float, N/m
        Initial stiffness.
    model : Bilinear
    delta_p0 : float, m
        Initial plastic drift.

    Returns
    -------
    F : (N,) ndarray, N
        Storey force.
    delta_p : (N,) ndarray, m
        Plastic drift of the elastic–perfectly-plastic branch.
    """
    x = np.asarray(delta, float)
    dy = model.yield_force / k
    a = model.hardening_ratio
    dp = np.empty_like(x)
    p = float(delta_p0)
    for j, xj in enumerate(x):
        e = xj - p
        if e > dy:
            p = xj - dy
        elif e < -dy:
            p = xj + dy
        dp[j] = p
    return a * k * x + (1 - a) * k * (x - dp), dp


def boucwen_skeleton(delta, k: float, model: BoucWen):
    """Closed-form virgin loading curve F(δ) for δ ≥ 0 from rest (z = 0), n ∈ {1, 2}.

    n = 1: z = (A/(β+γ)) (1 − exp(−(β+γ) δ/δ_y)); n = 2: z = √(A/(β+γ)) tanh(√(A(β+γ)) δ/δ_y).
    """
    x = np.asarray(delta, float)
    dy = model.yield_force / k
    s = model.beta + model.gamma
    if model.n == 1:
        z = model.A / s * (1 - np.exp(-s * x / dy))
    elif model.n == 2:
        z = np.sqrt(model.A / s) * np.tanh(np.sqrt(model.A * s) * x / dy)
    else:
        raise ValueError(f"closed-form skeleton only for n = 1 or 2, got n = {model.n:g}")
    return model.post_yield_ratio * k * x + (1 - model.post_yield_ratio) * model.yield_force * z


def boucwen_path(delta, k: float, model: BoucWen, z0: float = 0.0, *, rtol: float = 1e-12):
    """Storey force along a piecewise-monotonic drift path (z integrated in δ, rate independent).

    Between consecutive samples the drift is taken as monotonic; dz/dδ = (A − (β sgn(Δδ) |z|^{n−1} z +
    γ |z|^n)) / δ_y is integrated with scipy's DOP853 at tolerance ``rtol``.

    Returns
    -------
    F : (N,) ndarray, N
    z : (N,) ndarray
    """
    from scipy.integrate import solve_ivp

    x = np.asarray(delta, float)
    dy = model.yield_force / k
    z = np.empty_like(x)
    zj = float(z0)
    z[0] = zj
    for j in range(1, x.size):
        dx = x[j] - x[j - 1]
        if dx != 0:
            sgn = np.sign(dx)

            def rhs(_, y, sgn=sgn):
                az = abs(y[0])
                return [(model.A - model.beta * sgn * az ** (model.n - 1) * y[0] - model.gamma * az**model.n) / dy]

            sol = solve_ivp(rhs, (x[j - 1], x[j]), [zj], method="DOP853", rtol=rtol, atol=rtol * 1e-3)
            zj = float(sol.y[0, -1])
        z[j] = zj
    a = model.post_yield_ratio
    return a * k * x + (1 - a) * model.yield_force * z, z
