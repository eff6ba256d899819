"""Rerun replays of storey motion: a 3D building, time series and a ready-made layout in one ``.rrd`` file.

Everything is logged into a :class:`rerun.RecordingStream` passed in by the caller (no global ``rr.init``),
so runs can be written to files, sent to a viewer, or combined under a ``prefix``.

What a replay holds (entity paths reuse the MJCF names):

* ``world/ground``, ``world/storey_i`` — the ground slab and each storey slab (``Boxes3D``, static) moved by a
  ``Transform3D`` whose x translation is the *absolute* displacement × :data:`EXAGGERATION` (the storeys move
  by centimetres; a 12 m building would otherwise look still). ``world/columns`` — four columns per storey
  (``LineStrips3D`` between slab corners). The moving part is logged columnar, decimated to
  :data:`VIEW_RATE` Hz (enough for real-time playback). With an uncontrolled run for comparison the same
  building appears beside it, under ``world/uncontrolled/...``.
* ``plots/...`` on the ``sim_time`` timeline (a duration, s), at every sample of the run:
  ``ground_acc`` (m/s²); ``displacement/storey_i/{controlled,uncontrolled}`` and
  ``drift/storey_i/{controlled,uncontrolled}`` (m); ``force/storey_i`` (U_i, N);
  ``disturbance/storey_i/{omega0,omega0_hat}`` (ω0_i and the observer's estimate, N);
  ``sliding/storey_i`` (s_i). The estimate and s_i come from ``SimResult.diagnostics`` when present.
  ``events/divergence`` holds a text entry when a run was stopped.
* a blueprint (:func:`blueprint`): the 3D view and the ground acceleration on the left, one tab per
  quantity on the right with one plot per storey (top storey first).

Open a file with ``rerun recordings/NAME.rrd``.
"""

from __future__ import annotations

import math
import uuid
from pathlib import Path

import gymnasium
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from dobc_mj.atomic import atomic_path, check_output_file
from dobc_mj.physics.mjcf import SLAB_HALF, SLAB_THICK
from dobc_mj.viz import EXAGGERATION
from dobc_mj.physics.simulation import Divergence, SimResult

__all__ = [
    "EXAGGERATION",
    "VIEW_RATE",
    "APPLICATION_ID",
    "TIMELINE",
    "blueprint",
    "log_run",
    "save_run",
    "RerunRecorder",
]

#: Sample rate of the 3D view, Hz (the time series keep every sample of the run).
VIEW_RATE = 60.0
APPLICATION_ID = "dobc_mj"
#: The timeline every entity is logged on (a duration in s).
TIMELINE = "sim_time"

_GROUND_HALF = (SLAB_HALF[0] * 1.5, SLAB_HALF[1] * 1.5)  # as the MJCF ground slab
_COLUMN_INSET = 0.4  # m, columns stand this far inside the slab corners (as the MJCF column_i_j geoms)
_COLUMN_RADIUS = 0.25  # m, as the MJCF column capsules
_COMPARE_OFFSET = 8.0 * SLAB_HALF[0]  # m, x offset of the uncontrolled building in the 3D view
_STOREY_COLOURS = [(31, 119, 180), (44, 160, 44), (255, 127, 14), (214, 39, 40), (148, 103, 189),
                   (140, 86, 75), (227, 119, 194), (23, 190, 207)]  # fmt: skip
_GREY = (150, 150, 150)
_BLACK = (40, 40, 40)
_SLAB_RGBA = (191, 184, 166, 255)  # the MJCF rgba of slabs, ground and columns
_GHOST_RGBA = (214, 39, 40, 110)
_GROUND_RGBA = (115, 102, 89, 255)
_COLUMN_RGB = (140, 140, 153)


def _colour(i: int) -> tuple[int, int, int]:
    """Colour of storey i (1-based)."""
    return _STOREY_COLOURS[(i - 1) % len(_STOREY_COLOURS)]


def _path(prefix: str, path: str) -> str:
    prefix = prefix.strip("/")
    return f"{prefix}/{path}" if prefix else path


# ---------------------------------------------------------------------------------------------- blueprint
def blueprint(
    n: int,
    *,
    prefix: str = "",
    exaggeration: float = EXAGGERATION,
    total_height: float | None = None,
    compare: bool = False,
) -> rrb.Blueprint:
    """The layout of a replay of an ``n``-storey run.

    Left: the 3D building (×``exaggeration``) over the ground acceleration. Right: tabs for displacement,
    drift, control force, disturbance (ω0 and ω̂0) and sliding variable, each with one plot per storey,
    storey n at the top. ``prefix`` must match the one given to :func:`log_run`.

    Parameters
    ----------
    n : int
        Number of storeys.
    prefix : str
        Entity path prefix of the run (see :func:`log_run`).
    exaggeration : float
        Only for the 3D view's title.
    total_height : float, m, optional
        Building height; when given the 3D camera looks at the building from the front (−y), across the
        direction of motion. Default: the viewer's automatic camera.
    compare : bool
        The recording holds the uncontrolled building beside the controlled one (the camera frames both).
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"blueprint needs at least one storey, got n = {n}")
    eye = None
    if total_height is not None:
        H = float(total_height)
        xc = _COMPARE_OFFSET / 2 if compare else 0.0
        span = max(H, _COMPARE_OFFSET + 2 * _GROUND_HALF[0] if compare else 2 * _GROUND_HALF[0])
        eye = rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=(xc, -1.6 * span, 0.6 * H),
                                look_target=(xc, 0.0, 0.45 * H), eye_up=(0.0, 0.0, 1.0))
    p = lambda s: "/" + _path(prefix, s)  # noqa: E731

    def per_storey(group: str, title: str, symbol: str) -> rrb.Vertical:
        views = [
            rrb.TimeSeriesView(origin=p(f"plots/{group}/storey_{i}"), name=f"{symbol}_{i}",
                               plot_legend=rrb.PlotLegend(rrb.Corner2D.RightTop))
            for i in range(n, 0, -1)
        ]  # fmt: skip
        return rrb.Vertical(*views, name=title)

    left = rrb.Vertical(
        rrb.Spatial3DView(
            origin=p("world"),
            name=f"building (displacement ×{exaggeration:g})",
            line_grid=rrb.LineGrid3D(visible=False),
            eye_controls=eye,
        ),
        rrb.TimeSeriesView(origin=p("plots/ground_acc"), name="ground acceleration (m/s²)"),
        row_shares=[3, 1],
    )
    right = rrb.Tabs(
        per_storey("displacement", "displacement (m)", "d"),
        per_storey("drift", "drift (m)", "drift"),
        per_storey("force", "control force (N)", "U"),
        per_storey("disturbance", "disturbance ω0, ω̂0 (N)", "ω0"),
        per_storey("sliding", "sliding variable s", "s"),
        active_tab=0,
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[2, 3]),
        rrb.TimePanel(timeline=TIMELINE, state="expanded"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
    )


# ---------------------------------------------------------------------------------------------- logging
def _check(result, name: str) -> tuple[int, int]:
    """(N, n) of a run, after checking that the arrays the replay reads agree in shape."""
    t = np.asarray(result.t)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"{name}.t must be a non-empty 1-D array of times in s, got shape {t.shape}")
    N = t.size
    d = np.asarray(result.d)
    if d.ndim != 2 or d.shape[0] != N:
        raise ValueError(f"{name}.d must have shape (N, n) = ({N}, n), got {d.shape}")
    n = d.shape[1]
    for field in ("drift", "U", "omega0"):
        shape = np.shape(getattr(result, field))
        if shape != (N, n):
            raise ValueError(f"{name}.{field} must have shape ({N}, {n}) like {name}.d, got {shape}")
    for field in ("ground_acc", "ground_disp"):
        shape = np.shape(getattr(result, field))
        if shape != (N,):
            raise ValueError(f"{name}.{field} must have shape ({N},), got {shape}")
    if result.heights is None or np.shape(result.heights) != (n,):
        raise ValueError(f"{name}.heights must be the (n,) = ({n},) storey heights in m, got {result.heights!r}")
    if N > 1 and not np.all(np.diff(t) > 0):
        raise ValueError(f"{name}.t must be strictly increasing")
    return N, n


def _check_inputs(result, uncontrolled=None, exaggeration=EXAGGERATION, view_rate=VIEW_RATE, series_rate=None):
    """(N, n) of ``result`` after checking every input of :func:`log_run` (so that :func:`save_run` can
    refuse bad ones before it creates a file)."""
    try:
        ok = math.isfinite(exaggeration) and exaggeration > 0
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(f"exaggeration must be a positive finite factor, got {exaggeration!r}")
    for rate, what in ((view_rate, "view_rate"), (series_rate, "series_rate")):
        try:
            ok = rate is None or (math.isfinite(rate) and rate > 0)
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"{what} must be a positive rate in Hz or None, got {rate!r}")
    N, n = _check(result, "result")
    if uncontrolled is not None:
        _, nu = _check(uncontrolled, "uncontrolled")
        if nu != n:
            raise ValueError(f"uncontrolled has {nu} storeys, result has {n}")
    diag = getattr(result, "diagnostics", None) or {}
    for key in ("omega0_hat", "s"):
        arr = diag.get(key)
        if arr is not None and np.shape(arr) != (N, n):
            raise ValueError(f"result.diagnostics[{key!r}] must have shape ({N}, {n}), got {np.shape(arr)}")
    return N, n


def _time_column(t) -> rr.TimeColumn:
    """``sim_time`` column at ``t`` s, rounded to whole nanoseconds (rerun would truncate floats: 2999999 ns)."""
    ns = np.round(np.asarray(t, float) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _series(rec: rr.RecordingStream, path: str, t: np.ndarray, y: np.ndarray, name: str, colour, width=1.5):
    """One scalar series: all samples in one ``send_columns``, its style logged static."""
    rec.log(path, rr.SeriesLines(names=name, colors=colour, widths=width), static=True)
    rec.send_columns(path, indexes=[_time_column(t)],
                     columns=rr.Scalars.columns(scalars=np.ascontiguousarray(y, dtype=np.float64)))


def _view_samples(t: np.ndarray, rate: float | None) -> np.ndarray:
    """Indices of the samples shown in the 3D view: the first sample at or after each 1/rate tick, and the last."""
    if rate is None or t.size < 2 or rate * (t[-1] - t[0]) >= t.size:  # as many ticks as samples: keep all
        return np.arange(t.size)
    ticks = np.arange(0.0, t[-1], 1.0 / rate) + t[0]
    idx = np.unique(np.searchsorted(t, ticks - 1e-12))
    idx = idx[idx < t.size]
    return np.unique(np.append(idx, t.size - 1))


def _log_building(rec, root: str, result, exaggeration: float, rate: float | None, x0: float, slab_rgba,
                  fill: str) -> None:
    """Slabs and columns of one run under ``root`` (static geometry + columnar motion), drawn at x + ``x0``."""
    t = np.asarray(result.t, float)
    d, ground = np.asarray(result.d, float), np.asarray(result.ground_disp, float)
    n = d.shape[1]
    z = np.concatenate([[0.0], np.cumsum(result.heights)])
    k = _view_samples(t, rate)
    times = [_time_column(t[k])]
    # x of ground (column 0) and storeys, drawn exaggerated: (M, n + 1)
    x = x0 + exaggeration * np.column_stack([ground[k], d[k] + ground[k, None]])
    M = k.size

    hx, hy = _GROUND_HALF
    rec.log(f"{root}/ground", rr.Boxes3D(half_sizes=[(hx, hy, SLAB_THICK)], colors=[_GROUND_RGBA],
                                         fill_mode=fill, labels=["ground"], show_labels=False), static=True)
    for i in range(n + 1):
        entity = f"{root}/ground" if i == 0 else f"{root}/storey_{i}"
        if i > 0:
            rec.log(entity, rr.Boxes3D(half_sizes=[(SLAB_HALF[0], SLAB_HALF[1], SLAB_THICK)], colors=[slab_rgba],
                                       fill_mode=fill, labels=[f"storey_{i}"], show_labels=False), static=True)
        translation = np.column_stack([x[:, i], np.zeros(M), np.full(M, z[i])])
        rec.send_columns(entity, indexes=times, columns=rr.Transform3D.columns(translation=translation))

    # Columns: 4 per storey, from the top of slab i-1 to the bottom of slab i, at the slab corners. Unlike the
    # MJCF drawing (rigid with storey i) they lean with the drift, which the exaggeration makes visible.
    cx, cy = SLAB_HALF[0] - _COLUMN_INSET, SLAB_HALF[1] - _COLUMN_INSET
    corners = np.array([(-cx, -cy), (cx, -cy), (cx, cy), (-cx, cy)])
    strips = np.empty((M, n, 4, 2, 3))
    strips[..., 0, 0] = x[:, :-1, None] + corners[:, 0]
    strips[..., 1, 0] = x[:, 1:, None] + corners[:, 0]
    strips[..., :, 1] = corners[:, 1][:, None]
    strips[..., 0, 2] = (z[:-1] + SLAB_THICK)[:, None]
    strips[..., 1, 2] = (z[1:] - SLAB_THICK)[:, None]
    rec.log(f"{root}/columns", rr.LineStrips3D.from_fields(radii=_COLUMN_RADIUS, colors=[_COLUMN_RGB]), static=True)
    rec.send_columns(f"{root}/columns", indexes=times,
                     columns=rr.LineStrips3D.columns(strips=strips.reshape(M * n * 4, 2, 3)).partition([4 * n] * M))


def _divergence_event(rec, path: str, result, label: str) -> None:
    div = getattr(result, "divergence", None)
    if div is None:
        return
    rec.send_columns(path, indexes=[_time_column([div.time])],
                     columns=rr.TextLog.columns(text=[f"{label}: {div}"], level=["WARN"]))


def _decimate(t: np.ndarray, rate: float | None) -> np.ndarray:
    return np.arange(t.size) if rate is None else _view_samples(t, rate)


def log_run(
    rec: rr.RecordingStream,
    result: SimResult,
    *,
    uncontrolled: SimResult | None = None,
    exaggeration: float = EXAGGERATION,
    prefix: str = "",
    view_rate: float | None = VIEW_RATE,
    series_rate: float | None = None,
    send_blueprint: bool = True,
) -> None:
    """Log one run (and optionally its uncontrolled counterpart) into ``rec``.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Where to log; the caller owns it (see :func:`save_run` for a file).
    result : SimResult
        The run to show. Reads ``t`` (N,) s, ``d``, ``drift``, ``U``, ``omega0`` (N, n), ``ground_acc``,
        ``ground_disp`` (N,), ``heights`` (n,) m, ``diagnostics["s"]`` and ``diagnostics["omega0_hat"]``
        (N, n) when present, ``controller`` and ``divergence``.
    uncontrolled : SimResult, optional
        The same excitation without control, plotted on the same axes (``.../uncontrolled``) and drawn as a
        second building beside the first.
    exaggeration : float
        Scale of the displacements in the 3D view (default :data:`EXAGGERATION`).
    prefix : str
        Entity path prefix, to log several runs into one recording (e.g. ``"nominal"``).
    view_rate : float or None, Hz
        Sample rate of the 3D view (default :data:`VIEW_RATE`); None keeps every sample.
    series_rate : float or None, Hz
        Sample rate of the time series; None (default) keeps every sample.
    send_blueprint : bool
        Also send :func:`blueprint` (as the active and default layout).

    Notes
    -----
    The storey series of ``result`` are named ``controlled``, unless ``result`` is itself uncontrolled and no
    comparison is given, in which case they are ``uncontrolled``.
    """
    N, n = _check_inputs(result, uncontrolled, exaggeration, view_rate, series_rate)
    alone_uncontrolled = uncontrolled is None and result.controller == "uncontrolled"
    runs = [(result, "uncontrolled" if alone_uncontrolled else "controlled")]
    if uncontrolled is not None:
        runs.append((uncontrolled, "uncontrolled"))
    diag = getattr(result, "diagnostics", None) or {}
    w0_hat = diag.get("omega0_hat")
    s = diag.get("s")
    P = lambda path: _path(prefix, path)  # noqa: E731

    rec.log(P("world"), rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_building(rec, P("world"), result, exaggeration, view_rate, 0.0, _SLAB_RGBA, "solid")
    if uncontrolled is not None:
        _log_building(rec, P("world/uncontrolled"), uncontrolled, exaggeration, view_rate, _COMPARE_OFFSET,
                      _GHOST_RGBA, "transparentfillmajorwireframe")

    t_all = np.asarray(result.t, float)
    k = _decimate(t_all, series_rate)
    t = t_all[k]
    _series(rec, P("plots/ground_acc"), t, np.asarray(result.ground_acc)[k], "ẍg (m/s²)", _BLACK)
    for run, leaf in runs:
        kr = _decimate(np.asarray(run.t, float), series_rate)
        tr = np.asarray(run.t, float)[kr]
        for i in range(1, n + 1):
            colour = _colour(i) if leaf == "controlled" else _GREY
            label = f" {run.controller}"
            _series(rec, P(f"plots/displacement/storey_{i}/{leaf}"), tr, np.asarray(run.d)[kr, i - 1],
                    f"d_{i}{label}", colour)
            _series(rec, P(f"plots/drift/storey_{i}/{leaf}"), tr, np.asarray(run.drift)[kr, i - 1],
                    f"drift_{i}{label}", colour)
        _divergence_event(rec, P("events/divergence"), run, leaf)

    U, w0 = np.asarray(result.U), np.asarray(result.omega0)
    for i in range(1, n + 1):
        _series(rec, P(f"plots/force/storey_{i}"), t, U[k, i - 1], f"U_{i} {result.controller} (N)", _colour(i))
        _series(rec, P(f"plots/disturbance/storey_{i}/omega0"), t, w0[k, i - 1], f"ω0_{i} (N)", _BLACK)
        if w0_hat is not None:
            _series(rec, P(f"plots/disturbance/storey_{i}/omega0_hat"), t, np.asarray(w0_hat)[k, i - 1],
                    f"ω̂0_{i} (N)", _colour(i), width=2.0)
        if s is not None:
            _series(rec, P(f"plots/sliding/storey_{i}"), t, np.asarray(s)[k, i - 1], f"s_{i}", _colour(i))
    if send_blueprint:
        rec.send_blueprint(blueprint(n, prefix=prefix, exaggeration=exaggeration,
                                     total_height=float(np.sum(result.heights)), compare=uncontrolled is not None))


def save_run(path, result: SimResult, *, recording_id: str | None = None, **kwargs) -> Path:
    """Write :func:`log_run` of ``result`` to the ``.rrd`` file ``path`` (folders created); returns the path.

    ``kwargs`` go to :func:`log_run` (``uncontrolled``, ``exaggeration``, ``prefix``, …). The file is
    complete (flushed, footer written) when this returns. ``recording_id`` defaults to a fresh UUID.
    The file is written under a temporary name and renamed: an existing file at ``path`` is replaced only
    by a complete replay (never by a stub when an option is bad or the run is interrupted).
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"replay file {str(path)!r} must end in .rrd")
    options = {k: kwargs[k] for k in ("uncontrolled", "exaggeration", "view_rate", "series_rate") if k in kwargs}
    _check_inputs(result, **options)  # before the file exists: a bad option never leaves a stub behind
    check_output_file(path, "replay file")
    with atomic_path(path) as tmp:  # an existing replay is replaced only by a complete one
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
        rec.save(tmp)
        try:
            rec.send_recording_name(f"{result.controller}: {path.stem}")
            log_run(rec, result, **kwargs)
            rec.flush()
        finally:
            rec.disconnect()
    return path


# ---------------------------------------------------------------------------------------------- gym wrapper
_STATE_KEYS = ("t", "d", "d_dot", "drift")  # at t_{k+1} after a step, t_0 at reset
_SAMPLE_KEYS = ("sample_t", "acc_abs", "ground_acc", "U", "omega0")  # at t_k, the step's start


class RerunRecorder(gymnasium.Wrapper):
    """Record every episode of a ``dobc_mj/ShearFrame-v0`` env to its own ``.rrd`` replay.

    The env reports the raw physical response in ``info`` (see :class:`dobc_mj.envs.shear_frame_v0.ShearFrameEnv`):
    ``reset`` gives the state at t_0 (``t``, ``d``, ``d_dot``, ``drift``); each step gives the state it led
    to at t_{k+1} (same keys) and what was measured and applied at its start t_k (``sample_t``, ``acc_abs``,
    ``ground_acc``, ``U``, ``omega0``). The replay pairs them on t_0 … t_{N−1}, N = steps taken: every row
    holds the state and the sample of the same time (the final state t_N, after the last step, is not
    drawn). When an episode ends (terminated or truncated), is cut short by ``reset``, or the wrapper is
    closed, it is written with :func:`save_run` to ``path_pattern.format(episode=i)`` (i = 0, 1, …).

    Parameters
    ----------
    env : gymnasium.Env
        A ``ShearFrameEnv``, possibly wrapped.
    path_pattern : str
        Output path with an ``{episode}`` field, e.g. ``"recordings/episode_{episode:03d}.rrd"``.
    controller : Controller, optional
        The controller that drives the env (e.g. through ``dobc_mj.envs.shear_frame_v0.run_episode``): before each
        step its :meth:`~dobc_mj.control.base.Controller.diagnostics` (``s``, ``omega0_hat`` …, those of its call
        at t_k) are recorded with the step.
    name : str, optional
        Label of the runs in the plots; default the controller's name, else ``"agent"``.
    exaggeration : float
        3D displacement scale (see :func:`log_run`).
    heights : (n,) array_like, m, optional
        Storey heights for the 3D view; default ``env.unwrapped.structure.heights``.

    Attributes
    ----------
    paths : list of pathlib.Path
        The files written so far.

    Notes
    -----
    The env does not report the ground displacement; it is integrated from the sampled ``ground_acc``
    taken as piecewise linear between samples, from rest (exact when the record's step is a multiple of
    the control period, as El Centro's 0.02 s is of the default 5 ms). ``base_shear`` is not reported by
    the env and is NaN in :meth:`episode_result`.
    """

    def __init__(self, env, path_pattern: str = "recordings/episode_{episode:03d}.rrd", *, controller=None,
                 name: str | None = None, exaggeration: float = EXAGGERATION, heights=None):
        super().__init__(env)
        if "{episode" not in path_pattern:
            raise ValueError(f"path_pattern {path_pattern!r} needs an {{episode}} field")
        if not path_pattern.endswith(".rrd"):
            raise ValueError(f"path_pattern {path_pattern!r} must end in .rrd")
        if not (math.isfinite(exaggeration) and exaggeration > 0):
            raise ValueError(f"exaggeration must be a positive finite factor, got {exaggeration!r}")
        self.path_pattern = path_pattern
        self.controller = controller
        self.name = str(name or getattr(controller, "name", None) or "agent")
        self.exaggeration = float(exaggeration)
        self._heights = None if heights is None else np.asarray(heights, float)
        self.paths: list[Path] = []
        self._states: list[dict] | None = None
        self._samples: list[dict] = []
        self._divergence = None
        self._count = 0

    @staticmethod
    def _take(info: dict, keys, where: str) -> dict:
        missing = [k for k in keys if k not in info]
        if missing:
            raise ValueError(f"RerunRecorder: the env's {where} info lacks {missing}; it must report {list(keys)}")
        return {k: np.array(info[k], dtype=float) for k in keys}

    def reset(self, **kwargs):
        self._write()
        obs, info = self.env.reset(**kwargs)
        self._states = [self._take(info, _STATE_KEYS, "reset")]
        self._samples = []
        self._divergence = None
        return obs, info

    def step(self, action):
        if self._states is None:
            raise RuntimeError("RerunRecorder: call reset() before step()")
        diag = {}
        if self.controller is not None:  # its call at t_k came just before this step
            diag = {k: np.array(v, float) for k, v in self.controller.diagnostics().items()}
        obs, reward, terminated, truncated, info = self.env.step(action)
        sample = self._take(info, _SAMPLE_KEYS, "step")
        sample["diagnostics"] = diag
        self._samples.append(sample)
        self._states.append(self._take(info, _STATE_KEYS, "step"))
        if terminated and "divergence_time" in info:
            self._divergence = Divergence(float(info["divergence_time"]), int(info["divergence_storey"]),
                                          float(info["divergence_value"]), str(info.get("divergence", "diverged")))
        if terminated or truncated:
            self._write()
        return obs, reward, terminated, truncated, info

    def close(self):
        self._write()
        return super().close()

    def _heights_of(self, n: int) -> np.ndarray:
        h = self._heights
        if h is None:
            structure = getattr(self.env.unwrapped, "structure", None)
            h = None if structure is None else np.asarray(structure.heights, float)
        if h is None or h.shape != (n,):
            raise ValueError(f"RerunRecorder: pass heights=(n,) storey heights in m (n = {n}); "
                             "the env has no structure")
        return h

    def episode_result(self) -> SimResult | None:
        """The current episode as a :class:`SimResult` on t_0 … t_{N−1} (None before the first step)."""
        if not self._states or not self._samples:
            return None
        N = len(self._samples)
        states, samples = self._states[:N], self._samples
        t = np.array([float(s["t"]) for s in states])
        t_sample = np.array([float(s["sample_t"]) for s in samples])
        bad = np.abs(t - t_sample) > 1e-9 * max(1.0, float(np.max(np.abs(t))))
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"RerunRecorder: step {k} reports sample_t = {t_sample[k]} s but the state before it "
                             f"is at t = {t[k]} s")
        state = lambda key: np.stack([s[key] for s in states])  # noqa: E731
        sample = lambda key: np.stack([s[key] for s in samples])  # noqa: E731
        d = state("d")
        n = d.shape[1]
        a = sample("ground_acc").reshape(N)
        vg, xg = _integrate_piecewise_linear(t, a)
        keys = set.intersection(*(set(s["diagnostics"]) for s in samples))
        diagnostics = {k: np.stack([s["diagnostics"][k] for s in samples]) for k in sorted(keys)}
        return SimResult(
            t=t, d=d, d_dot=state("d_dot"), acc_abs=sample("acc_abs"), drift=state("drift"),
            base_shear=np.full(N, np.nan), U=sample("U"), omega0=sample("omega0"), ground_acc=a, ground_vel=vg,
            ground_disp=xg, diagnostics=diagnostics, divergence=self._divergence, controller=self.name,
            heights=self._heights_of(n),
        )

    def _write(self) -> None:
        result = self.episode_result()
        self._states, self._samples = None, []
        if result is None:
            return
        path = Path(self.path_pattern.format(episode=self._count))
        self._count += 1
        self.paths.append(save_run(path, result, exaggeration=self.exaggeration))


def _integrate_piecewise_linear(t: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and displacement (N,) from rest of the piecewise-linear acceleration ``a`` sampled at ``t``."""
    h = np.diff(t)
    dv = h * (a[:-1] + a[1:]) / 2
    v = np.concatenate([[0.0], np.cumsum(dv)])
    dx = h * v[:-1] + h**2 * (2 * a[:-1] + a[1:]) / 6
    return v, np.concatenate([[0.0], np.cumsum(dx)])
