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
from xml.sax.saxutils import quoteattr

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


def _comment_text(text) -> str:
    """``text`` safe inside an XML comment: no "--" (which ends or breaks a comment), no control characters."""
    text = "".join(c if c.isprintable() else " " for c in str(text))
    while "--" in text:
        text = text.replace("--", "- -")
    return text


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
    if structure.hysteresis is not None:
        kg, k_links = _hysteresis_linear_springs(structure, kg, k_links)
    if force_limit is not None:
        try:
            limits = np.asarray(force_limit, float)
        except (TypeError, ValueError):
            raise ValueError(f"force_limit must be a number or {n} numbers in N, got {force_limit!r}") from None
        if limits.shape not in ((), (1,), (n,)):
            raise ValueError(f"force_limit must be one value or {n} (one per storey), got shape {limits.shape}")
        limits = np.broadcast_to(limits.reshape(-1) if limits.shape == (1,) else limits, (n,))
        if np.any(~np.isfinite(limits)) or np.any(limits <= 0):
            raise ValueError(f"force_limit must be positive and finite, got {force_limit!r}")
    if not timestep > 0:
        raise ValueError(f"timestep must be positive, got {timestep}")
    if devices is not None:
        if force_limit is not None:
            raise ValueError("give the capacity either as force_limit or in devices (ActuatorSpec.capacity), not both")
        devices.check(timestep)
        devices.capacities(1 if devices.placement == "amd" else n)  # one capacity, or one per device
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
    name = quoteattr("".join(c if c.isprintable() else " " for c in str(model_name or f"shear_frame_{n}")))

    pairs = sorted(set(k_links) | set(c_links) | {(i, i + 1) for i in range(n - 1)})
    lines = [
        f"<!-- {_comment_text(structure.name)}: {n}-storey shear frame on a moving ground.",
        "     Generated by dobc_mj.physics.mjcf.building_xml(); do not edit by hand (a test compares this file with",
        "     the generator). Units: SI (m, kg, s, N). Requires MuJoCo >= 4.0.",
        "     DOFs: ground_joint = absolute ground displacement x_g (m), driven through ground_drive, whose",
        "           activation is the ground acceleration (m/s^2) and whose control is its rate (m/s^3);",
        "           x_i = d_i, storey i displacement RELATIVE to the ground (m), eq. (1) of the paper.",
        "     Springs/dampers: joint stiffness/damping of x_i = element from storey i to the ground;",
        "           fixed tendon drift_i (d_i - d_{i-1}) and link_i_j (d_j - d_i) = elements between storeys.",
        "     Actuators: u_i = control force on storey i (N). Exogenous forces enter as qfrc_applied on x_i.",
        f"     Ground armature {armature:.4g} kg = {GROUND_ARMATURE_RATIO:g} x total storey mass."
        + _hysteresis_header(structure) + " -->",
        f"<mujoco model={name}>",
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
    lines += _hysteresis_tendons(structure)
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
    lines += _hysteresis_actuators(structure)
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
    lines += _hysteresis_sensors(structure)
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
    caps = devices.capacities(len(targets))  # the command saturates, and so does the force
    ranges = [""] * len(targets) if caps is None else [
        f' ctrlrange="-{_num(c)} {_num(c)}" forcerange="-{_num(c)} {_num(c)}"' for c in caps]  # fmt: skip
    return [f'    <{kind} name="{name}" {target}{rng}{attrs}/>' for (name, target), rng in zip(targets, ranges)]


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


# ------------------------------------------------------------------ hysteretic storeys
# Storey i's law acts on the drift δ_i (tendon drift_i). Its hardening part α k_i stays the storey spring
# (joint x_1 for storey 1, tendon drift_i above); the rest is written here:
#   Bilinear — the elastic–perfectly-plastic part: a fixed tendon yield_i (same coefficients as drift_i) with
#     springyield δ_y = F_y / k_i and no stiffness of its own carries the plastic drift δ_p in mjData.plastic
#     (mjSTATE_PLASTIC; MuJoCo's exact return map after every step), and the actuator hyst_i on it applies
#     −(1 − α) k_i clip(δ − δ_p, ±δ_y) through mjcb_act_bias, evaluated at every integrator stage (MuJoCo's own
#     plastic spring would apply the unclipped k (δ − δ_p) inside a step: first-order accurate only).
#     biasprm = [(1 − α) k_i, δ_y, 0 …, BILINEAR_TAG].
#   Bouc–Wen — an actuator hyst_i on drift_i whose activation is z (dyntype="user", integrated by MuJoCo's
#     integrator with qpos/qvel; ż from mjcb_act_dyn, dobc_mj.physics.hysteresis) and whose force is
#     −(1 − α) F_y z (gaintype fixed). dynprm = [A, β, γ, n, δ_y, 0 …, BOUCWEN_TAG].

#: dynprm[9] of a Bouc–Wen actuator: the compiled callback only integrates actuators carrying this tag.
BOUCWEN_TAG = 15.0051
#: biasprm[9] of a bilinear storey's actuator.
BILINEAR_TAG = 15.0052


def _hysteresis_header(structure: Structure) -> str:
    """Header lines naming the hysteretic storeys (empty for a linear frame: its file is unchanged)."""
    if structure.hysteresis is None:
        return ""
    kinds = ", ".join(f"{i + 1}: {'linear' if h is None else h.kind}" for i, h in enumerate(structure.hysteresis))
    return (
        f"\n     Hysteretic storeys ({kinds}): storey springs keep the hardening part alpha k_i; actuators hyst_i"
        "\n           add the rest (bilinear: on tendon yield_i, plastic drift in mjData.plastic, force from"
        "\n           mjcb_act_bias; Bouc-Wen: activation z, dyntype user, rate from mjcb_act_dyn). The callbacks"
        "\n           are installed by dobc_mj.physics.hysteresis.install(); without them the model is not valid."
    )


def _hysteresis_linear_springs(structure: Structure, kg, k_links):
    """Storey springs with each hysteretic storey's k_i replaced by its linear (hardening) part α k_i."""
    kg = np.array(kg, float)
    k_links = dict(k_links)
    k = structure.storey_stiffness()
    for i, hm in enumerate(structure.hysteresis):
        if hm is None:
            continue
        lin = hm.hardening_ratio * k[i]
        if i == 0:
            kg[0] = lin
        elif lin != 0:
            k_links[(i - 1, i)] = lin
        else:
            k_links.pop((i - 1, i), None)
    return kg, k_links


def _hysteresis_tendons(structure: Structure) -> list[str]:
    """Fixed tendons ``yield_i`` carrying the plastic drift of bilinear storeys (no stiffness of their own)."""
    if structure.hysteresis is None:
        return []
    k = structure.storey_stiffness()
    lines = []
    for i, hm in enumerate(structure.hysteresis):
        if hm is None or hm.kind != "bilinear":
            continue
        lines.append(f'    <fixed name="yield_{i + 1}" springlength="0" springyield="{_num(hm.yield_force / k[i])}">')
        lines.append(f'      <joint joint="x_{i + 1}" coef="1"/>')
        if i > 0:
            lines.append(f'      <joint joint="x_{i}" coef="-1"/>')
        lines.append("    </fixed>")
    return lines


def _hysteresis_actuators(structure: Structure) -> list[str]:
    """Actuators ``hyst_i``: Bouc–Wen (activation z) or bilinear (clipped plastic spring) storey forces."""
    if structure.hysteresis is None:
        return []
    k = structure.storey_stiffness()
    lines = []
    for i, hm in enumerate(structure.hysteresis):
        if hm is None:
            continue
        dy = hm.yield_force / k[i]
        if hm.kind == "bouc-wen":
            dyn = [hm.A, hm.beta, hm.gamma, hm.n, dy, 0, 0, 0, 0, BOUCWEN_TAG]
            gain = -(1 - hm.post_yield_ratio) * hm.yield_force
            lines.append(
                f'    <general name="hyst_{i + 1}" tendon="drift_{i + 1}" dyntype="user" '
                f'dynprm="{" ".join(_num(v) for v in dyn)}" gainprm="{_num(gain)}" ctrllimited="false"/>'
            )
        else:
            bias = [(1 - hm.hardening_ratio) * k[i], dy, 0, 0, 0, 0, 0, 0, 0, BILINEAR_TAG]
            lines.append(
                f'    <general name="hyst_{i + 1}" tendon="yield_{i + 1}" gainprm="0" biastype="user" '
                f'biasprm="{" ".join(_num(v) for v in bias)}" ctrllimited="false"/>'
            )
    return lines


def _hysteresis_sensors(structure: Structure) -> list[str]:
    """``hyst_force_i``: the hysteretic part of storey i's force as its actuator applies it (N, along δ_i)."""
    if structure.hysteresis is None:
        return []
    return [
        f'    <actuatorfrc name="hyst_force_{i + 1}" actuator="hyst_{i + 1}"/>'
        for i, hm in enumerate(structure.hysteresis)
        if hm is not None
    ]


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
