"""Failure classes of a finished run: what makes a result *not a result* (numpy only).

A run is scored by the benchmark criteria only when nothing below happened; otherwise it is reported by its
class and the time the condition was first met, never as a number.

=====================  ===================================================================================
``numerical``          the run was stopped: non-finite state, a MuJoCo warning, |d| beyond the divergence
                       limit, a non-finite or huge applied force (:class:`~dobc_mj.physics.simulation.Divergence`)
``structural``         peak inter-storey drift ratio above the validity limit of the *linear* model (default
                       2.5 %): the real frame would have yielded or collapsed, the linear response is invalid
``not settling``       after the record, in the free-vibration tail, the response does not decay: the RMS drift
                       of the tail's last seconds is above a share of that of its first seconds *and* above
                       the uncontrolled building's over the same last seconds (a persistent exogenous
                       disturbance keeps the uncontrolled building moving: that is not a failure)
``controller request`` the controller commanded more than the actuators' capacity during more than a stated
                       share of the samples (the actuators clipped; the law is not the one that was designed)
=====================  ===================================================================================

The order above is the severity order: :attr:`RunAssessment.primary` is the most severe class found.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FailureClass", "Failure", "FailureCriteria", "RunAssessment", "TailStats", "tail_stats",
           "settling_failure", "classify_run", "DEFAULT_CRITERIA"]


class FailureClass(enum.Enum):
    """Why a run is not a valid result (values are the labels used in tables and CSV files)."""

    NUMERICAL = "numerical"
    STRUCTURAL = "structural"
    NOT_SETTLING = "not settling"
    CONTROLLER_REQUEST = "controller request"

    @property
    def severity(self) -> int:
        """0 for the most severe (the order of the class's definition)."""
        return list(FailureClass).index(self)


@dataclass(frozen=True)
class Failure:
    """One failure: its class, when it was first met (s, or None), the storey (1-based, or None) and why."""

    kind: FailureClass
    time: float | None
    storey: int | None
    value: float
    detail: str

    def __str__(self) -> str:
        at = "" if self.time is None else f" at {self.time:.2f} s"
        return f"{self.kind.value}{at}: {self.detail}"


@dataclass(frozen=True)
class FailureCriteria:
    """Thresholds of the failure classes.

    Attributes
    ----------
    drift_ratio_limit : float
        Peak |δ_i|/h_i above which the linear model is invalid (``structural``). Default 0.025: 2.5 %, the
        life-safety transient drift of FEMA 356 (Table C1-3) for steel moment frames (collapse prevention:
        5 %); well past first yield (≈0.5–1 %), so the linear frame's response is already optimistic before.
    request_share : float
        Largest share of the samples in which the commanded force may exceed the capacity (on any storey)
        before ``controller request`` is reported. Default 0.10.
    settle_window : float, s
        Length of the windows at the start and the end of the free-vibration tail. Default 2 s.
    decay_ratio_limit : float
        ``not settling`` when RMS(drift, last window) > this × RMS(drift, first window of the tail) for some
        storey. Default 0.5: the paper's uncontrolled building (ζ ≈ 5 %, f₁ ≈ 1.2 Hz) decays by ~1/50 over a
        10 s tail; a limit cycle keeps ≈ 1.
    settled_floor : float
        A tail whose last-window RMS is below this × the peak drift over the record is settled whatever the
        ratio (round-off and tiny residuals are not a failure). Default 1e-3.
    reference_ratio_limit : float
        With the uncontrolled run of the same episode given, ``not settling`` also needs RMS(drift, last
        window) > this × the uncontrolled one. Default 1.
    """

    drift_ratio_limit: float = 0.025
    request_share: float = 0.10
    settle_window: float = 2.0
    decay_ratio_limit: float = 0.5
    settled_floor: float = 1e-3
    reference_ratio_limit: float = 1.0

    def __post_init__(self):
        for name in ("drift_ratio_limit", "settle_window", "decay_ratio_limit", "settled_floor",
                     "reference_ratio_limit"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"FailureCriteria.{name} must be a positive number, got {v!r}")
        if not (0 <= self.request_share < 1):
            raise ValueError(f"FailureCriteria.request_share must be in [0, 1), got {self.request_share!r}")


DEFAULT_CRITERIA = FailureCriteria()
DEFAULT_CRITERIA_WINDOW = DEFAULT_CRITERIA.settle_window


@dataclass(frozen=True)
class RunAssessment:
    """The failures of one run (empty: a valid result), most severe first."""

    failures: tuple[Failure, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def primary(self) -> Failure | None:
        return self.failures[0] if self.failures else None

    @property
    def label(self) -> str:
        """``"ok"`` or the primary class's label."""
        return "ok" if self.ok else self.primary.kind.value

    def __str__(self) -> str:
        return "ok" if self.ok else "; ".join(str(f) for f in self.failures)

    def with_failure(self, failure: Failure | None) -> "RunAssessment":
        """This assessment with ``failure`` added (unchanged for None)."""
        if failure is None:
            return self
        return RunAssessment(tuple(sorted(self.failures + (failure,), key=lambda f: f.kind.severity)))


@dataclass(frozen=True)
class TailStats:
    """The free-vibration tail of a run: its start (s) and per-storey drift RMS (m) over its first and last
    ``window`` s, and the peak drift (m) over the record before it."""

    record_end: float
    window: float
    rms_start: np.ndarray
    rms_end: np.ndarray
    peak: np.ndarray


def tail_stats(run, record_end: float, window: float = DEFAULT_CRITERIA_WINDOW) -> TailStats | None:
    """:class:`TailStats` of ``run`` (``t``, ``drift``), or None when the tail is shorter than two windows."""
    t = np.asarray(run.t, float)
    drift = np.asarray(run.drift, float)
    tail = t > record_end + 1e-12
    if not tail.any() or (~tail).sum() == 0 or t[-1] - record_end < 2 * window:
        return None
    first = tail & (t <= record_end + window)
    last = t >= t[-1] - window
    return TailStats(float(record_end), float(window), _window_rms(drift, first), _window_rms(drift, last),
                     np.max(np.abs(drift[~tail]), axis=0))  # fmt: skip


def settling_failure(stats: TailStats | None, criteria: FailureCriteria = None,
                     reference: TailStats | None = None) -> Failure | None:  # fmt: skip
    """The ``not settling`` failure of a run's tail (None when it settles or there is no tail).

    ``reference`` is the uncontrolled run's tail over the same episode (None: the decay test alone).
    """
    if stats is None:
        return None
    c = DEFAULT_CRITERIA if criteria is None else criteria
    r0, r1 = stats.rms_start, stats.rms_end
    bad = (r1 > c.decay_ratio_limit * r0) & (r1 > c.settled_floor * stats.peak)
    if reference is not None:
        bad &= r1 > c.reference_ratio_limit * reference.rms_end
    if not bad.any():
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(r0 > 0, r1 / r0, np.inf)
    i = int(np.argmax(np.where(bad, ratio, -np.inf)))
    w = stats.window
    detail = (f"storey {i + 1} drift RMS over the last {w:g} s of the free-vibration tail is {ratio[i]:.2f} × that "
              f"of its first {w:g} s (> {c.decay_ratio_limit:g})")
    if reference is not None:
        detail += f" and {r1[i] / max(reference.rms_end[i], 1e-300):.3g} × the uncontrolled building's"
    return Failure(FailureClass.NOT_SETTLING, stats.record_end, i + 1, float(ratio[i]),
                   detail + ": sustained oscillation")

def _window_rms(y: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(y[mask] ** 2, axis=0))


def classify_run(run, *, capacity=None, record_end: float | None = None,
                 criteria: FailureCriteria = DEFAULT_CRITERIA, reference=None,
                 command_map=None) -> RunAssessment:  # fmt: skip
    """Classify a finished run (a :class:`~dobc_mj.physics.simulation.SimResult` or the same arrays).

    Parameters
    ----------
    run : SimResult or similar
        Uses ``t`` (N,) s, ``drift`` (N, n) m, ``heights`` (n,) m, ``divergence``, and for the request class
        ``U_request`` (N, n) N (missing or None: not checked).
    capacity : float or (n,) array_like, N, optional
        The actuators' force capacity; None (unlimited) skips the request class.
    record_end : float, s, optional
        End of the ground motion; samples after it are the free-vibration tail. None, or a tail shorter than
        two windows: the settling check is skipped.
    criteria : FailureCriteria
    command_map : (m, n) ndarray, optional
        Device commands f = T U of the storey-force requests (inter-storey devices); the capacity applies to
        f. None: the identity.
    reference : SimResult or TailStats, optional
        The uncontrolled run of the same episode, for the settling test (see :func:`settling_failure`).

    Returns
    -------
    RunAssessment
    """
    found: list[Failure] = []
    div = getattr(run, "divergence", None)
    if div is not None:
        found.append(Failure(FailureClass.NUMERICAL, float(div.time), int(div.storey), float(div.value), div.reason))
    t = np.asarray(run.t, float)
    drift = np.asarray(run.drift, float)
    h = np.asarray(run.heights, float)
    if t.size and drift.size:
        ratio = np.abs(drift) / h
        if not np.all(np.isfinite(ratio)) and div is None:
            k = int(np.argmax(~np.all(np.isfinite(ratio), axis=1)))
            found.append(Failure(FailureClass.NUMERICAL, float(t[k]), None, float("nan"), "non-finite drift"))
        ratio = np.where(np.isfinite(ratio), ratio, np.inf)
        over = ratio > criteria.drift_ratio_limit
        if over.any():
            k, i = np.argwhere(over)[0]
            peak = float(ratio.max())
            found.append(Failure(FailureClass.STRUCTURAL, float(t[k]), int(i) + 1, peak,
                                 f"peak drift ratio {100 * peak:.2f} % > {100 * criteria.drift_ratio_limit:g} % "
                                 "(linear model invalid: yield/collapse)"))  # fmt: skip
        if record_end is not None and div is None:
            ref = reference
            if ref is not None and not isinstance(ref, TailStats):
                ref = tail_stats(ref, float(record_end), criteria.settle_window)
            f = settling_failure(tail_stats(run, float(record_end), criteria.settle_window), criteria, ref)
            if f is not None:
                found.append(f)
    U_req = getattr(run, "U_request", None)
    if capacity is not None and U_req is not None and np.size(U_req):
        U_req = np.asarray(U_req, float)
        if command_map is not None:
            U_req = U_req @ np.asarray(command_map, float).T
        cap = np.broadcast_to(np.asarray(capacity, float), U_req.shape[1:])
        beyond = np.abs(U_req) > cap * (1 + 1e-9)
        rows = beyond.any(axis=1)
        share = float(rows.mean())
        if share > criteria.request_share:
            k = int(np.argmax(rows))
            peak = float(np.max(np.abs(U_req) / cap))
            found.append(Failure(FailureClass.CONTROLLER_REQUEST, float(t[k]), None, share,
                                 f"commanded force beyond capacity in {100 * share:.1f} % of the samples "
                                 f"(> {100 * criteria.request_share:g} %), peak request {peak:.3g} × capacity"))
    found.sort(key=lambda f: f.kind.severity)
    return RunAssessment(tuple(found))
