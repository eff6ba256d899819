"""dobc-mj: a MuJoCo testbed for seismic vibration control of buildings.

The paper's system (composite disturbance-observer-based control + terminal sliding mode control for
uncertain structural systems) on a four-storey shear frame shaken through its moving ground.

The package is layered; each layer imports only those before it:

* :mod:`dobc_mj.model` — structure, perturbations, ground motions, the exosystem (numpy/scipy);
* :mod:`dobc_mj.control` — controller interface, observer, TSMC, baselines, registry (never MuJoCo);
* :mod:`dobc_mj.physics` — MJCF, simulation, compiled kernels, batch, exact reference, validation;
* :mod:`dobc_mj.evaluation` — ASCE criteria, the comparison suite;
* :mod:`dobc_mj.envs` (the Gymnasium env) and :mod:`dobc_mj.viz` (replays, figures);
* :mod:`dobc_mj.jobs` — the paper job; :mod:`dobc_mj.cli` — the ``dobc-mj`` command.

``import dobc_mj`` is light (numpy and scipy); it imports neither MuJoCo, Gymnasium nor matplotlib.
``import dobc_mj.envs`` registers the Gymnasium environment ``dobc_mj/ShearFrame-v0``.
"""

from importlib.metadata import PackageNotFoundError, version

from dobc_mj.model.structure import Structure, paper_building, shear_building

try:
    __version__ = version("dobc-mj")
except PackageNotFoundError:  # a source checkout that was not installed
    __version__ = "0.0.0+local"

__all__ = ["Structure", "paper_building", "shear_building", "library_versions", "__version__"]

_LIBRARIES = ("numpy", "scipy", "mujoco", "cvxpy", "clarabel", "control", "gymnasium", "rerun-sdk", "matplotlib",
              "numba")  # fmt: skip


def library_versions() -> dict[str, str | None]:
    """Python and the installed versions of the libraries a result depends on (for JSON provenance)."""
    import platform

    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in _LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    out["dobc-mj"] = __version__
    return out
