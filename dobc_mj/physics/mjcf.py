"""MJCF for an n-storey frame on a moving ground: one function builds every model.

The generated model (see ``mjcf/README.md`` for the derivation):

* ``ground`` — a body on the slide joint ``ground_joint`` (absolute ground displacement x_g, m). It carries
  a very large armature and is driven by the actuator ``ground_drive``, an integrator whose activation *is*
  the ground acceleration (m/s²) and whose control is its rate (m/s³). The ground therefore moves with the
  record, and its motion is (to ~1e-9) independent of the building's reaction.
* ``storey_i`` — children of ``ground``, each on the slide joint ``x_i``: d_i, the displacement of storey i
  *relative to the ground* (eq. (1)). The mass matrix then holds M exactly, and the ground's acceleration
  loads the storeys with −M·1·ẍg: the earthquake term Bω ω1 of eq. (1) with ω1 = −ẍg, felt, not applied.
* K and C are split into elements: an element from storey i to the ground (the row sum) is the stiffness /
  damping of joint ``x_i``; an element between storeys i and j is a fixed tendon (``drift_j`` when j = i+1,
  ``link_i_j`` otherwise) whose length is d_j − d_i.
* ``u_i`` — a motor per storey (N, gear 1) for the control forces U. The exogenous disturbance ω0 enters as
  ``qfrc_applied`` on ``x_i``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from dobc_mj.model.structure import Structure, paper_building

__all__ = [
    "building_xml",
    "scene_xml",
    "GROUND_ARMATURE_RATIO",
    "GROUND_MASS_RATIO",
    "paper_mjcf_path",
    "paper_scene_path",
    "PAPER_MODEL_FILE",
]

#: Ground armature as a multiple of the total storey mass. The building's reaction R on the ground (at most
#: ~1e8 N here) then perturbs the ground acceleration by R / armature ≲ 1e-11 m/s² — far below the RK4 error.
GROUND_ARMATURE_RATIO = 1e12
#: Mass of the ground slab as a multiple of the total storey mass (only its share of the drive force).
GROUND_MASS_RATIO = 0.1
PAPER_MODEL_FILE = "shear_frame_4.xml"
PAPER_SCENE_FILE = "scene.xml"

SLAB_HALF = (4.0, 4.0)  # m, half side lengths of a floor slab (drawing only)
SLAB_THICK = 0.15  # m, half thickness


def _num(x: float) -> str:
    """Shortest repr that round-trips exactly (the file must reproduce the matrices to 1e-15)."""
    return repr(float(x)) if float(x) != int(x) or abs(x) >= 1e16 else str(int(x))


def building_xml(
    structure: Structure,
    *,
    model_name: str | None = None,
    timestep: float = 1e-3,
    integrator: str = "RK4",
    force_limit: float | np.ndarray | None = None,
    devices=None,
    sensors=None,
) -> str:
    """MJCF text of ``structure`` standing on a moving ground.

    Parameters
    ----------
    structure : Structure
        Its K and C must be realisable by springs/dampers (symmetric, off-diagonals ≤ 0, row sums ≥ 0) and
        M must be diagonal (lumped storey masses).
    model_name : str, optional
        Default ``shear_frame_<n>``.
    timestep : float, s
    integrator : {"RK4", "Euler", "implicit", "implicitfast"}
    force_limit : float or (n,) array_like, N, optional
        Actuator force limits |u_i| ≤ limit (``forcerange``); None for unlimited.
    devices : ActuatorSpec, optional
        The actuators (:class:`dobc_mj.model.devices.ActuatorSpec`: capacity, lag, delay, placement). None:
        the paper's ideal ground-reacting motors (the file is then exactly the one without this argument).
        Not together with ``force_limit``.
    sensors : SensorSpec, optional
        Delay and sampling of the measurement sensors ``meas_*`` (:class:`dobc_mj.model.devices.SensorSpec`),
        added beside the undelayed ones the simulation records. None: none added.

    Raises
    ------
    ValueError
        When M is not diagonal or K/C is not a spring/damper network, naming the matrix and entry.
    """
    n = structure.n
    M = structure.M
    off = M - np.diag(np.diag(M))
    if np.any(off != 0):
        i, j = np.argwhere(off != 0)[0]
        raise ValueError(f"M must be diagonal (lumped storey masses) for the MJCF building; M[{i},{j}] = {M[i, j]:g}")
    kg, k_links = structure.spring_network("K")
    cg, c_links = structure.spring_network("C")
    if force_limit is not None:
        limits = np.broadcast_to(np.asarray(force_limit, float), (n,))
        if np.any(~np.isfinite(limits)) or np.any(limits <= 0):
            raise ValueError(f"force_limit must be positive and finite, got {force_limit!r}")
    if not timestep > 0:
        raise ValueError(f"timestep must be positive, got {timestep}")
    if devices is not None:
        if force_limit is not None:
            raise ValueError("give the capacity either as force_limit or in devices (ActuatorSpec.capacity), not both")
        devices.check(timestep)
        if devices.ideal:
            devices = None
    if sensors is not None:
        sensors.check(timestep)
    if integrator not in {"RK4", "Euler", "implicit", "implicitfast"}:
        raise ValueError(f"unknown integrator {integrator!r}")

    masses = np.diag(M)
    total = float(masses.sum())
    armature = GROUND_ARMATURE_RATIO * total
    ground_mass = GROUND_MASS_RATIO * total
    z = np.cumsum(structure.heights)
    name = model_name or f"shear_frame_{n}"

    pairs = sorted(set(k_links) | set(c_links) | {(i, i + 1) for i in range(n - 1)})
    lines = [
        f"<!-- {structure.name}: {n}-storey shear frame on a moving ground.",
        "     Generated by dobc_mj.physics.mjcf.building_xml(); do not edit by hand (a test compares this file with",
        "     the generator). Units: SI (m, kg, s, N). Requires MuJoCo >= 4.0.",
        "     DOFs: ground_joint = absolute ground displacement x_g (m), driven through ground_drive, whose",
        "           activation is the ground acceleration (m/s^2) and whose control is its rate (m/s^3);",
        "           x_i = d_i, storey i displacement RELATIVE to the ground (m), eq. (1) of the paper.",
        "     Springs/dampers: joint stiffness/damping of x_i = element from storey i to the ground;",
        "           fixed tendon drift_i (d_i - d_{i-1}) and link_i_j (d_j - d_i) = elements between storeys.",
        "     Actuators: u_i = control force on storey i (N). Exogenous forces enter as qfrc_applied on x_i.",
        f"     Ground armature {armature:.4g} kg = {GROUND_ARMATURE_RATIO:g} x total storey mass. -->",
        f'<mujoco model="{name}">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_num(timestep)}" integrator="{integrator}"/>',
        '  <visual>',
        '    <global offwidth="1280" offheight="720"/>',
        '  </visual>',
        "",
        "  <default>",
        '    <default class="frame">',
        '      <geom type="box" contype="0" conaffinity="0"/>',
        '      <joint type="slide" axis="1 0 0" limited="false"/>',
        '      <site type="sphere" size="0.1"/>',
        '      <default class="slab">',
        f'        <geom size="{_num(SLAB_HALF[0])} {_num(SLAB_HALF[1])} {_num(SLAB_THICK)}" rgba="0.75 0.72 0.65 1"/>',
        "      </default>",
        '      <default class="column">',
        '        <geom type="capsule" size="0.25" mass="0" rgba="0.55 0.55 0.6 1"/>',
        "      </default>",
        '      <default class="ground">',
        f'        <geom size="{_num(SLAB_HALF[0] * 1.5)} {_num(SLAB_HALF[1] * 1.5)} {_num(SLAB_THICK)}" rgba="0.45 0.4 0.35 1"/>',
        "      </default>",
        "    </default>",
        '    <default class="storey_motor">',
        '      <motor gear="1"/>',
        "    </default>",
        "  </default>",
        "",
        "  <worldbody>",
        '    <body name="ground" childclass="frame">',
        f'      <joint name="ground_joint" armature="{_num(armature)}"/>',
        f'      <geom name="ground_slab" class="ground" mass="{_num(ground_mass)}"/>',
        '      <site name="ground_site"/>',
    ]
    for i in range(n):
        attrs = ""
        if kg[i] != 0:
            attrs += f' stiffness="{_num(kg[i])}"'
        if cg[i] != 0:
            attrs += f' damping="{_num(cg[i])}"'
        lines += [
            f'      <body name="storey_{i + 1}" pos="0 0 {_num(z[i])}">',
            f'        <joint name="x_{i + 1}"{attrs}/>',
            f'        <geom name="slab_{i + 1}" class="slab" mass="{_num(masses[i])}"/>',
            f'        <site name="site_{i + 1}"/>',
        ]
        # Columns down to the storey below: drawing only (massless, no contacts).
        hz = _num(-structure.heights[i] + SLAB_THICK)
        for c, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1))):
            x, y = _num(sx * (SLAB_HALF[0] - 0.4)), _num(sy * (SLAB_HALF[1] - 0.4))
            lines.append(
                f'        <geom name="column_{i + 1}_{c + 1}" class="column" fromto="{x} {y} {_num(-SLAB_THICK)} {x} {y} {hz}"/>'
            )
        if devices is not None and devices.placement == "amd" and i == n - 1:
            lines += _amd_body_lines(devices, float(masses.sum()))
        lines.append("      </body>")
    lines += ["    </body>", "  </worldbody>", "", "  <tendon>"]
    lines.append('    <fixed name="drift_1">')
    lines.append('      <joint joint="x_1" coef="1"/>')
    lines.append("    </fixed>")
    for i, j in pairs:
        tname = f"drift_{j + 1}" if j == i + 1 else f"link_{i + 1}_{j + 1}"
        attrs = ""
        if (i, j) in k_links:
            attrs += f' stiffness="{_num(k_links[(i, j)])}" springlength="0"'
        if (i, j) in c_links:
            attrs += f' damping="{_num(c_links[(i, j)])}"'
        lines += [
            f'    <fixed name="{tname}"{attrs}>',
            f'      <joint joint="x_{j + 1}" coef="1"/>',
            f'      <joint joint="x_{i + 1}" coef="-1"/>',
            "    </fixed>",
        ]
    lines += ["  </tendon>", "", "  <actuator>"]
    lines.append(
        f'    <general name="ground_drive" joint="ground_joint" dyntype="integrator" gainprm="{_num(armature + ground_mass)}"/>'
    )
    if devices is None:
        for i in range(n):
            fr = ""
            if force_limit is not None:
                fr = f' forcerange="{_num(-limits[i])} {_num(limits[i])}"'
            lines.append(f'    <motor name="u_{i + 1}" class="storey_motor" joint="x_{i + 1}"{fr}/>')
    else:
        lines += _device_actuator_lines(n, devices, timestep, integrator)
    lines += ["  </actuator>", "", "  <sensor>"]
    lines.append('    <jointpos name="ground_disp" joint="ground_joint"/>')
    lines.append('    <jointvel name="ground_vel" joint="ground_joint"/>')
    lines.append('    <accelerometer name="ground_acc" site="ground_site"/>')
    for i in range(n):
        lines.append(f'    <jointpos name="d_{i + 1}" joint="x_{i + 1}"/>')
    for i in range(n):
        lines.append(f'    <jointvel name="v_{i + 1}" joint="x_{i + 1}"/>')
    for i in range(n):
        lines.append(f'    <accelerometer name="acc_{i + 1}" site="site_{i + 1}"/>')
    for i in range(n):
        lines.append(f'    <tendonpos name="drift_{i + 1}" tendon="drift_{i + 1}"/>')
    if devices is not None and devices.placement == "amd":
        lines += ['    <jointpos name="amd_disp" joint="amd_joint"/>', '    <jointvel name="amd_vel" joint="amd_joint"/>']
    if sensors is not None:
        lines += _measurement_sensor_lines(n, sensors, timestep)
    lines += ["  </sensor>", "", "  <keyframe>"]
    nq = n + 1 + (devices is not None and devices.placement == "amd")
    lines.append(f'    <key name="rest" qpos="{" ".join(["0"] * nq)}"/>')
    lines += ["  </keyframe>", "</mujoco>", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- devices, sensors
def _amd_body_lines(devices, building_mass: float) -> list[str]:
    """The active mass damper: a body on its own slide joint on the roof (inside ``storey_n``)."""
    m_a = devices.amd_mass_ratio * building_mass
    attrs = ""
    if devices.amd_frequency is not None:
        w = 2 * np.pi * devices.amd_frequency
        attrs += f' stiffness="{_num(m_a * w * w)}"'
        if devices.amd_damping_ratio > 0:
            attrs += f' damping="{_num(2 * devices.amd_damping_ratio * m_a * w)}"'
    if devices.stroke is not None:
        attrs += f' range="{_num(-devices.stroke)} {_num(devices.stroke)}" limited="true"'
    return [
        f'        <body name="amd" pos="0 0 {_num(2 * SLAB_THICK)}">',
        f'          <joint name="amd_joint"{attrs}/>',
        f'          <geom name="amd_mass" size="1 1 {_num(SLAB_THICK)}" mass="{_num(m_a)}" rgba="0.8 0.3 0.2 1"/>',
        '          <site name="amd_site"/>',
        "        </body>",
    ]


def _device_actuator_lines(n: int, devices, timestep: float, integrator: str) -> list[str]:
    """``u_i`` (ground / inter-storey) or ``u_amd``, with capacity, first-order lag and delay."""
    attrs = ""
    if devices.capacity is not None:
        c = _num(devices.capacity)
        attrs += f' ctrlrange="-{c} {c}" forcerange="-{c} {c}"'  # the command saturates, and so does the force
    k = devices.delay_steps(timestep)
    if k:
        attrs += f' delay="{_num(devices.delay)}" nsample="{k}"'
    if devices.time_constant is not None:
        # filterexact is exact under Euler but wrong under RK4 (its activation is off by ~1e-2 of a step
        # response at h/τ = 0.05, checked); "filter" under RK4 is RK4's own (1 − r^j, |r − e^(−h/τ)| ~ (h/τ)⁵/120)
        dyn = "filterexact" if integrator in ("Euler",) else "filter"
        kind = f'general dyntype="{dyn}" dynprm="{_num(devices.time_constant)}" gainprm="1"'
    else:
        kind = 'motor gear="1"'
    if devices.placement == "ground":
        targets = [(f"u_{i + 1}", f'joint="x_{i + 1}"') for i in range(n)]
    elif devices.placement == "interstorey":
        targets = [(f"u_{i + 1}", f'tendon="drift_{i + 1}"') for i in range(n)]
    else:
        targets = [("u_amd", 'joint="amd_joint"')]
    return [f'    <{kind} name="{name}" {target}{attrs}/>' for name, target in targets]


def _measurement_sensor_lines(n: int, sensors, timestep: float) -> list[str]:
    """``meas_*``: the instruments a controller reads, with MuJoCo's delay and sampling interval."""
    kd, ki = sensors.delay_steps(timestep), sensors.interval_steps(timestep)
    attrs = ""
    if kd or ki:
        # the buffer must reach back `delay`; with an interval, samples are `interval` apart
        nsample = max(1, int(np.ceil(kd / ki)) + 1 if ki else kd)
        attrs += f' nsample="{nsample}"'
        if kd:
            attrs += f' delay="{_num(sensors.delay)}"'
        if ki:
            # MuJoCo samples at the first step whose (accumulated, floating-point) time reaches k·period: a
            # period shortened by 1e-9 of itself keeps the samples on the steps k·period/h for any record
            # shorter than ~1e5 periods (its offset k·period·1e-9 stays far below half a step).
            attrs += f' interval="{_num(sensors.interval * (1 - 1e-9))}"'
    lines = [f'    <accelerometer name="meas_ground_acc" site="ground_site"{attrs}/>']
    lines += [f'    <accelerometer name="meas_acc_{i + 1}" site="site_{i + 1}"{attrs}/>' for i in range(n)]
    lines += [f'    <jointpos name="meas_d_{i + 1}" joint="x_{i + 1}"{attrs}/>' for i in range(n)]
    lines += [f'    <jointvel name="meas_v_{i + 1}" joint="x_{i + 1}"{attrs}/>' for i in range(n)]
    return lines


def scene_xml(model_file: str = PAPER_MODEL_FILE, n: int = 4, total_height: float = 12.0) -> str:
    """A scene (floor, light, two named cameras) that includes ``model_file``."""
    h = float(total_height)
    return "\n".join(
        [
            "<!-- Scene for the shear frame: floor, light and cameras. Drawing only: nothing here touches the",
            "     dynamics (the floor does not collide). Generated by dobc_mj.physics.mjcf.scene_xml(). -->",
            f'<mujoco model="scene_{n}">',
            f'  <include file="{model_file}"/>',
            "  <visual>",
            '    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>',
            "  </visual>",
            "  <asset>",
            '    <texture type="skybox" builtin="gradient" rgb1="0.6 0.75 0.9" rgb2="0.95 0.95 1" width="512" height="512"/>',
            '    <texture type="2d" name="grid" builtin="checker" rgb1="0.3 0.35 0.3" rgb2="0.25 0.3 0.25" width="300" height="300"/>',
            '    <material name="grid" texture="grid" texrepeat="10 10" reflectance="0.1"/>',
            "  </asset>",
            "  <worldbody>",
            f'    <light name="sun" pos="0 -20 {_num(2 * h + 10)}" dir="0 0.5 -1" directional="true"/>',
            '    <geom name="floor" type="plane" size="40 40 0.1" pos="0 0 -0.2" material="grid" contype="0" conaffinity="0"/>',
            f'    <camera name="front" pos="0 {_num(-3 * h)} {_num(h / 2)}" xyaxes="1 0 0 0 0 1"/>',
            f'    <camera name="iso" pos="{_num(1.9 * h)} {_num(-1.9 * h)} {_num(1.2 * h)}" mode="targetbody" target="storey_{max(1, n // 2)}"/>',
            "  </worldbody>",
            "</mujoco>",
            "",
        ]
    )


def _mjcf_dir() -> Path:
    """The shipped model folder ``dobc_mj/mjcf`` (package data; in a checkout, a link to the repo's ``mjcf/``)."""
    folder = Path(str(resources.files("dobc_mj"))) / "mjcf"
    if not (folder / PAPER_MODEL_FILE).is_file():
        raise FileNotFoundError(f"the shipped MJCF {PAPER_MODEL_FILE} is missing from {folder}")
    return folder


def paper_mjcf_path() -> Path:
    """Path of the shipped MJCF of the paper's building (package data, never the CWD)."""
    return _mjcf_dir() / PAPER_MODEL_FILE


def paper_scene_path() -> Path:
    return _mjcf_dir() / PAPER_SCENE_FILE


def write_paper_files(folder: Path) -> list[Path]:
    """Regenerate ``mjcf/`` for the paper's building (used by ``python -m dobc_mj.physics.mjcf``)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    s = paper_building()
    out = [folder / PAPER_MODEL_FILE, folder / PAPER_SCENE_FILE]
    out[0].write_text(building_xml(s))
    out[1].write_text(scene_xml(PAPER_MODEL_FILE, s.n, float(np.sum(s.heights))))
    return out


if __name__ == "__main__":  # pragma: no cover - maintenance entry point
    import sys

    for p in write_paper_files(Path(sys.argv[1] if len(sys.argv) > 1 else "mjcf")):
        print("wrote", p)
