"""A 5-joint serial arm read from a data file: forward kinematics and inverse kinematics for a tool pose.

Place in the flow: images -> reconstruction -> segmentation -> measurement -> TIndex -> reports. The placement
step (`pipeline.measurement.placement`) asks whether the arm can put its instrument on a contact patch, pointing
along the patch's normal, within its joint limits; the links' capsules then go to `clearance.py`.

Frame: the arm frame of datasets/README.md (metres, origin at the shoulder, +Y ahead, +X right, +Z up).
Joints (radians in the API, degrees in the data files and results.json):
  q1 azimuth about +Z, 0 = ahead, + towards +X: the arm plane holds u = (sin q1, cos q1, 0) and +Z;
  q2 elevation of the upper arm above the horizontal (about m = u x z), q3 elbow and q4 wrist relative to
  the link before (same axis): the turret axis t points at q2 + q3 + q4 in the (u, z) plane;
  q5 turret about t: the instrument points along a = cos q5 a0 - sin q5 m, a0 = t turned -90 deg in the plane
  (a0 = -Z when t is horizontal ahead), and its contact face is at P = T + tool_length a, T the turret centre.
So the tool pose is 5 numbers (P, and the direction a): 5 joints, no redundancy. Without a lateral offset
the closed form gives up to 8 solutions (azimuth or azimuth + 180 deg, either sign of t, elbow up or down);
with one, damped least squares starts from those of the same arm without it. Models: arms/<name>.toml (every
shipped one marked approximate, with its sources).
"""
from __future__ import annotations

import functools
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ARMS_DIR = Path(__file__).resolve().parent / "arms"
JOINTS = 5


@dataclass(frozen=True)
class ArmModel:
    """The arm's lengths (m), link radii (m) and joint limits (radians, (5, 2) rows [min, max])."""

    name: str
    shoulder_offset_m: tuple[float, float]
    upper_arm_m: float
    forearm_m: float
    turret_offset_m: float
    tool_length_m: float
    limits_rad: np.ndarray
    joint_names: tuple[str, ...]
    lateral_offset_m: float = 0.0
    radii_m: tuple[float, float, float] = (0.05, 0.05, 0.12)
    """Capsule radii of the upper arm, the forearm and the turret (wrist -> turret centre)."""
    instrument_margin_m: float = 0.01
    approximate: bool = True
    sources: tuple[str, ...] = ()

    @property
    def reach_m(self) -> float:
        """Farthest contact-face point from the elevation axis (arm stretched, instrument in line)."""
        return self.upper_arm_m + self.forearm_m + math.hypot(self.turret_offset_m, self.tool_length_m)


@dataclass(frozen=True)
class ArmPose:
    """Forward kinematics of one joint vector: the joint centres and the tool's axes (arm frame, metres)."""

    joints_rad: np.ndarray
    shoulder: np.ndarray
    """The elevation axis' centre (3,)."""
    elbow: np.ndarray
    wrist: np.ndarray
    turret: np.ndarray
    tool: np.ndarray
    """The instrument's contact face (3,)."""
    approach: np.ndarray
    """Unit direction the instrument points along (into the surface) (3,)."""
    turret_axis: np.ndarray


@dataclass(frozen=True)
class IkResult:
    """Every solution within the joint limits, (k, 5) radians; `reason` when there is none."""

    solutions: np.ndarray
    reason: str | None
    """None, "out of reach" (no joint vector gives the pose) or "joint limit" (some do, none within limits)."""
    unlimited: int = 0
    """How many solutions there were before the joint limits."""


def _number(table: dict, key: str, path: Path, where: str) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{path}: {where}.{key} must be a finite number, got {value!r}")
    return float(value)


def read_arm_model(path: str | Path) -> ArmModel:
    """An ArmModel from a TOML data file (format: arms/msl_like.toml); ValueError naming the file and field."""
    path = Path(path)
    table = tomllib.loads(path.read_text())
    geometry, radii = table.get("geometry", {}), table.get("radii", {})
    joints = table.get("joint", [])
    if len(joints) != JOINTS:
        raise ValueError(f"{path}: [[joint]] must list {JOINTS} joints, got {len(joints)}")
    limits = np.array([[_number(j, "min_deg", path, f"joint[{i}]"), _number(j, "max_deg", path, f"joint[{i}]")]
                       for i, j in enumerate(joints)])
    if np.any(limits[:, 0] >= limits[:, 1]):
        raise ValueError(f"{path}: every joint needs min_deg < max_deg")
    offset = geometry.get("shoulder_offset_m", [0.0, 0.0])
    if not (isinstance(offset, list) and len(offset) == 2):
        raise ValueError(f"{path}: geometry.shoulder_offset_m must be [ahead, up]")
    lengths = {k: _number(geometry, k, path, "geometry")
               for k in ("upper_arm_m", "forearm_m", "turret_offset_m", "tool_length_m")}
    if lengths["upper_arm_m"] <= 0 or lengths["forearm_m"] <= 0 or lengths["tool_length_m"] <= 0:
        raise ValueError(f"{path}: geometry lengths must be positive")
    return ArmModel(
        name=str(table.get("name", path.stem)), shoulder_offset_m=(float(offset[0]), float(offset[1])),
        limits_rad=np.radians(limits), joint_names=tuple(str(j.get("name", f"q{i + 1}")) for i, j in enumerate(joints)),
        lateral_offset_m=float(geometry.get("lateral_offset_m", 0.0)),
        radii_m=tuple(_number(radii, k, path, "radii") for k in ("upper_arm_m", "forearm_m", "turret_m")),
        instrument_margin_m=_number(radii, "instrument_margin_m", path, "radii"),
        approximate=bool(table.get("approximate", True)), sources=tuple(table.get("sources", ())), **lengths)


def shipped_arm_models() -> list[str]:
    """The names of the arm models shipped in arms/ (sorted)."""
    return sorted(p.stem for p in ARMS_DIR.glob("*.toml"))


@functools.cache
def arm_model(name: str) -> ArmModel:
    """A shipped model by name (arms/<name>.toml); KeyError listing the shipped ones when there is none."""
    if not re.fullmatch(r"[A-Za-z0-9_-]+", name or "") or not (ARMS_DIR / f"{name}.toml").is_file():
        raise KeyError(f"no arm model {name!r}; shipped: {', '.join(shipped_arm_models())}")
    return read_arm_model(ARMS_DIR / f"{name}.toml")


def _plane(q1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.array([math.sin(q1), math.cos(q1), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    return u, z, np.cross(u, z)


def forward(model: ArmModel, joints_rad) -> ArmPose:
    """Joint centres and tool axes for joints (5,) radians (see the module docstring for the conventions)."""
    q = np.asarray(joints_rad, dtype=np.float64).reshape(JOINTS)
    u, z, m = _plane(q[0])
    shoulder = model.shoulder_offset_m[0] * u + model.shoulder_offset_m[1] * z
    phi1, phi2, phi3 = q[1], q[1] + q[2], q[1] + q[2] + q[3]
    elbow = shoulder + model.upper_arm_m * (math.cos(phi1) * u + math.sin(phi1) * z)
    wrist = elbow + model.forearm_m * (math.cos(phi2) * u + math.sin(phi2) * z) + model.lateral_offset_m * m
    t = math.cos(phi3) * u + math.sin(phi3) * z
    a0 = math.sin(phi3) * u - math.cos(phi3) * z
    a = math.cos(q[4]) * a0 - math.sin(q[4]) * m
    turret = wrist + model.turret_offset_m * t
    return ArmPose(joints_rad=q, shoulder=shoulder, elbow=elbow, wrist=wrist, turret=turret,
                   tool=turret + model.tool_length_m * a, approach=a, turret_axis=t)


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def _closed_form(model: ArmModel, tool: np.ndarray, approach: np.ndarray) -> list[np.ndarray]:
    """Every joint vector (radians, wrapped to -pi..pi) placing `tool` with `approach`, no limits, no lateral
    offset (it is ignored here)."""
    turret = tool - model.tool_length_m * approach
    if math.hypot(turret[0], turret[1]) < 1e-9:
        return []   # the turret on the azimuth axis: any azimuth, left out (a measure-zero case)
    base = math.atan2(turret[0], turret[1])
    out = []
    for q1 in (base, base + math.pi):
        u, z, m = _plane(q1)
        t = np.cross(m, approach)
        if np.linalg.norm(t) < 1e-9:
            continue   # the approach along the elevation axis: out of every arm plane
        t /= np.linalg.norm(t)
        for sign in (1.0, -1.0):
            ts = sign * t
            phi3 = math.atan2(ts @ z, ts @ u)
            wrist = turret - model.turret_offset_m * ts
            r = wrist @ u - model.shoulder_offset_m[0]
            h = wrist @ z - model.shoulder_offset_m[1]
            l1, l2 = model.upper_arm_m, model.forearm_m
            c3 = (r * r + h * h - l1 * l1 - l2 * l2) / (2 * l1 * l2)
            if abs(c3) > 1.0 + 1e-12:
                continue
            for elbow_sign in (1.0, -1.0):
                q3 = elbow_sign * math.acos(min(1.0, max(-1.0, c3)))
                q2 = math.atan2(h, r) - math.atan2(l2 * math.sin(q3), l1 + l2 * math.cos(q3))
                q4 = phi3 - q2 - q3
                a0 = math.sin(phi3) * u - math.cos(phi3) * z
                q5 = math.atan2(-(approach @ m), approach @ a0)
                out.append(_wrap(np.array([q1, q2, q3, q4, q5])))
    return out


def pose_error(model: ArmModel, joints_rad, tool, approach) -> tuple[float, float]:
    """(position error m, approach-direction error rad) of joints against the wanted tool pose."""
    pose = forward(model, joints_rad)
    cos = float(np.clip(pose.approach @ approach, -1.0, 1.0))
    return float(np.linalg.norm(pose.tool - tool)), math.acos(cos)


def solve_dls(model: ArmModel, tool, approach, start_rad, damping: float = 0.02, iterations: int = 100,
              tolerance_m: float = 1e-6) -> np.ndarray | None:
    """Damped least squares from start (5,) radians to the pose (tool (3,) m, approach (3,) unit): the joint
    vector, or None when it does not converge (position within tolerance_m, direction within 1e-5 rad).
    Residual: 3 position + 3 direction components; Jacobian by central differences."""
    tool, approach = np.asarray(tool, float), np.asarray(approach, float)
    q = np.asarray(start_rad, dtype=np.float64).copy()

    def residual(joints):
        pose = forward(model, joints)
        return np.concatenate([pose.tool - tool, pose.approach - approach])

    for _ in range(iterations):
        e = residual(q)
        if np.linalg.norm(e[:3]) < tolerance_m and np.linalg.norm(e[3:]) < 1e-5:
            return _wrap(q)
        step = 1e-6
        J = np.stack([(residual(q + step * d) - residual(q - step * d)) / (2 * step) for d in np.eye(JOINTS)], 1)
        q = q - J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
    e = residual(q)
    return _wrap(q) if np.linalg.norm(e[:3]) < tolerance_m and np.linalg.norm(e[3:]) < 1e-5 else None


def _within(model: ArmModel, q: np.ndarray) -> bool:
    return bool(np.all(q >= model.limits_rad[:, 0] - 1e-9) and np.all(q <= model.limits_rad[:, 1] + 1e-9))


def inverse(model: ArmModel, tool, approach) -> IkResult:
    """All joint vectors (radians) that put the instrument's face at `tool` (3,) m pointing along `approach`
    (3,) (normalised here), within the joint limits. Closed form without a lateral offset, else damped least
    squares seeded by the closed form of the arm without it. Duplicates (within 1e-6 rad) are dropped."""
    tool = np.asarray(tool, dtype=np.float64).reshape(3)
    approach = np.asarray(approach, dtype=np.float64).reshape(3)
    approach = approach / np.linalg.norm(approach)
    if model.lateral_offset_m == 0.0:
        candidates = _closed_form(model, tool, approach)
    else:
        import dataclasses

        plain = dataclasses.replace(model, lateral_offset_m=0.0)
        seeds = _closed_form(plain, tool, approach)
        candidates = [q for q in (solve_dls(model, tool, approach, s) for s in seeds) if q is not None]
    unique: list[np.ndarray] = []
    for q in candidates:
        if not any(np.all(np.abs(_wrap(q - p)) < 1e-6) for p in unique):
            unique.append(q)
    kept = [q for q in unique if _within(model, q)]
    reason = None if kept else ("joint limit" if unique else "out of reach")
    return IkResult(solutions=np.array(kept).reshape(-1, JOINTS), reason=reason, unlimited=len(unique))
