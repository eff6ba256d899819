"""The exogenous disturbance of Assumption A1: ξ̇ = W ξ, ω0 = V ξ (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = ["Exosystem", "paper_exosystem", "PAPER_W", "PAPER_V", "DEFAULT_XI0"]

#: W and V of Section 4 (V in N).
PAPER_W = np.array([[0.0, 6.0, 0.0, 0.0], [-5.0, 0.0, 0.0, 0.0], [3.0, 0.0, -8.0, 0.0], [1.0, 0.0, 0.0, -6.0]])
PAPER_V = np.diag([8.0, 2.0, 3.0, 5.0]) * 1e4
#: ξ(0) is not given in the paper. Default: all ones, so every storey sees a disturbance of 2e4–8e4 N
#: (a harmonic part at √30 rad/s plus decaying parts). Configurable everywhere ξ(0) is used.
DEFAULT_XI0 = np.ones(4)
#: Samples per block of the uniform-grid evaluation of :meth:`Exosystem.xi`.
_BLOCK = 128
_GRID_CACHE: dict = {}  # (W, ξ0, t0, h, N) → ξ on that grid (the last few)
for _a in (PAPER_W, PAPER_V, DEFAULT_XI0):
    _a.setflags(write=False)


@dataclass(frozen=True)
class Exosystem:
    """Linear exosystem ξ̇ = W ξ, ω0 = V ξ of Assumption A1.

    Parameters
    ----------
    W : (q, q) array_like, 1/s
    V : (n, q) array_like, N
        Maps ξ to the storey disturbance forces ω0.
    xi0 : (q,) array_like
        ξ(0).
    """

    W: np.ndarray
    V: np.ndarray
    xi0: np.ndarray

    def __post_init__(self):
        W = np.array(self.W, dtype=float)
        V = np.array(self.V, dtype=float)
        xi0 = np.array(self.xi0, dtype=float).reshape(-1)
        q = W.shape[0]
        if W.shape != (q, q):
            raise ValueError(f"W must be square, got shape {W.shape}")
        if V.ndim != 2 or V.shape[1] != q:
            raise ValueError(f"V must have {q} columns like W, got shape {V.shape}")
        if xi0.shape != (q,):
            raise ValueError(f"xi0 must have {q} entries like W, got {xi0.shape}")
        for name, a in (("W", W), ("V", V), ("xi0", xi0)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} has a non-finite entry")
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def xi(self, t) -> np.ndarray:
        """ξ(t) = exp(W t) ξ(0); ``t`` scalar → (q,), (N,) → (N, q).

        On a uniform grid t_k = t_0 + k h (the simulation's case) ξ follows the exact one-step recurrence
        ξ_{k+1} = e^{W h} ξ_k, evaluated a block of :data:`_BLOCK` samples at a time: ξ_{mB+j} = e^{W h j} ξ_{mB}
        (one matrix product per block, e^{W h j} = e^{W h} e^{W h (j−1)}) and ξ_{(m+1)B} = e^{W h B} ξ_{mB}. No per-sample ``expm``, no Python
        loop over samples; round-off grows with the number of blocks (~N/B · 1e-16), not of samples.
        """
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            return scipy.linalg.expm(self.W * float(t)) @ self.xi0
        flat = t.reshape(-1)
        q = self.xi0.size
        steps = np.diff(flat)
        if flat.size > 2 and np.allclose(steps, steps[0], rtol=1e-9, atol=1e-15):
            h = float(steps[0])
            key = (self.W.tobytes(), self.xi0.tobytes(), float(flat[0]), h, flat.size)
            if key in _GRID_CACHE:  # every episode of a sweep asks for the same grid
                return _GRID_CACHE[key].copy().reshape(t.shape + (q,))
            B = min(_BLOCK, flat.size)
            powers = np.empty((B, q, q))  # e^{W h j}, j < B
            powers[0] = np.eye(q)
            Phi = scipy.linalg.expm(self.W * h)
            for j in range(1, B):
                powers[j] = Phi @ powers[j - 1]
            Phi_B = Phi @ powers[B - 1]
            nblock = -(-flat.size // B)
            starts = np.empty((nblock, q))
            xi = scipy.linalg.expm(self.W * flat[0]) @ self.xi0
            for m in range(nblock):
                starts[m] = xi
                xi = Phi_B @ xi
            out = np.einsum("jpq,mq->mjp", powers, starts).reshape(nblock * B, q)[: flat.size]
            if len(_GRID_CACHE) >= 8:
                _GRID_CACHE.pop(next(iter(_GRID_CACHE)))
            _GRID_CACHE[key] = out.copy()
        else:
            out = np.stack([scipy.linalg.expm(self.W * tk) @ self.xi0 for tk in flat]) if flat.size else np.empty((0, q))
        return out.reshape(t.shape + (q,))

    def omega0(self, t) -> np.ndarray:
        """ω0(t) = V ξ(t), N; shape like :meth:`xi` with n columns."""
        return self.xi(t) @ self.V.T

    def with_xi0(self, xi0) -> "Exosystem":
        return Exosystem(self.W, self.V, xi0)


def paper_exosystem(xi0=None) -> Exosystem:
    """W, V of Section 4 with ξ(0) = ``xi0`` (default :data:`DEFAULT_XI0`)."""
    return Exosystem(PAPER_W, PAPER_V, DEFAULT_XI0 if xi0 is None else xi0)
