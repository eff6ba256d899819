"""dobc-mj: a MuJoCo testbed for seismic vibration control of buildings.

The paper's system (composite disturbance-observer-based control + terminal sliding mode control for
uncertain structural systems) on a four-storey shear frame shaken through its moving ground.

Importing the package registers the Gymnasium environment ``dobc_mj/ShearFrame-v0``.
"""

from importlib.metadata import PackageNotFoundError, version

from .structure import Structure, paper_building, shear_building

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


def _register_envs() -> None:
    import gymnasium

    if "dobc_mj/ShearFrame-v0" not in gymnasium.registry:
        gymnasium.register(id="dobc_mj/ShearFrame-v0", entry_point="envs.shear_frame_v0:ShearFrameEnv")


_register_envs()
