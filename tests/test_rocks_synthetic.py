"""An analytic stereo scene for the rock tests: a ground plane (optionally undulating) and half-buried ellipsoids.

Both cameras are ray-cast against the same surfaces, so the left/right pair is a genuine rectified stereo pair
(a 3-D procedural texture, shifted by the exact disparity), and `points_camera` is exact. The truth of each rock
is computed from its analytic shape: the exposed part (above the ground) has a footprint that is the ellipse where
the ground cuts the ellipsoid (or its equator, when the centre stands above the ground), and a volume centroid
found by integrating the exposed solid on a fine grid.

The module also holds the tests of the scene builder itself (the geometry the other tests stand on).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from datasets.model import ArmConfig, Dataset, Intrinsics, ScienceEntry
from pipeline.reconstruction import Reconstruction

GROUND_Z = -0.6
"""The ground in the arm frame (Z up, origin at the shoulder): the shoulder stands 0.6 m above flat ground."""


@dataclass
class Ellipsoid:
    centre_xy: tuple[float, float]
    """Arm frame, metres."""
    semi_axes: tuple[float, float, float]
    """a (along the yawed x axis), b, c (vertical), metres."""
    yaw_deg: float = 0.0
    sink: float = 0.3
    """Fraction of the vertical semi-axis below ground: the centre sits at ground - sink * c."""
    albedo: float = 0.75


@dataclass
class Shadow:
    """A dark patch painted on the ground (no height): a shadow must not become a rock."""

    centre_xy: tuple[float, float]
    radius: float
    darkness: float = 0.25


@dataclass
class Scene:
    rocks: list[Ellipsoid]
    shadows: list[Shadow] = field(default_factory=list)
    width: int = 320
    height: int = 240
    focal_px: float = 300.0
    baseline_m: float = 0.12
    camera_arm_m: tuple[float, float, float] = (0.0, -0.25, 0.45)
    pitch_deg: float = 38.0
    undulation_m: float = 0.0
    """Amplitude of a gentle sinusoidal terrain (wavelength ~1.6 m)."""
    reach_m: float = 2.3
    science: tuple[tuple[tuple[int, int], float], ...] = ()


def camera_pose(scene: Scene) -> np.ndarray:
    """T_arm_from_camera: camera x right, y down, z forward, pitched down by pitch_deg."""
    theta = np.radians(scene.pitch_deg)
    z_axis = np.array([0.0, np.cos(theta), -np.sin(theta)])
    y_axis = np.array([0.0, -np.sin(theta), -np.cos(theta)])
    x_axis = np.cross(y_axis, z_axis)
    T = np.eye(4)
    T[:3, :3] = np.c_[x_axis, y_axis, z_axis]
    T[:3, 3] = scene.camera_arm_m
    return T


def ground_z(scene: Scene, x, y):
    if scene.undulation_m == 0.0:
        return np.full(np.broadcast(x, y).shape, GROUND_Z)
    return GROUND_Z + scene.undulation_m * np.sin(2 * np.pi * x / 1.6) * np.cos(2 * np.pi * y / 1.9)


def _rock_rotation(rock: Ellipsoid) -> np.ndarray:
    psi = np.radians(rock.yaw_deg)
    return np.array([[np.cos(psi), -np.sin(psi), 0.0], [np.sin(psi), np.cos(psi), 0.0], [0.0, 0.0, 1.0]])


def _rock_centre(rock: Ellipsoid, scene: Scene) -> np.ndarray:
    x, y = rock.centre_xy
    return np.array([x, y, float(ground_z(scene, x, y)) - rock.sink * rock.semi_axes[2]])


def _texture(points: np.ndarray) -> np.ndarray:
    """A band-limited 3-D texture (sum of plane waves, periods 1-5 cm): the same surface point looks the same
    from both cameras."""
    rng = np.random.default_rng(7)
    value = np.zeros(points.shape[:-1])
    for _ in range(10):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        k = 2 * np.pi / rng.uniform(0.01, 0.05)
        value += np.sin(points @ (k * direction) + rng.uniform(0, 2 * np.pi))
    return 0.5 + 0.05 * value


def _cast(scene: Scene, origin: np.ndarray, R: np.ndarray):
    """Ray-cast the scene from a camera at `origin` with rotation R (arm from camera): hit points, rock ids, shade."""
    u, v = np.meshgrid(np.arange(scene.width, dtype=np.float64), np.arange(scene.height, dtype=np.float64))
    cx, cy = (scene.width - 1) / 2, (scene.height - 1) / 2
    rays_camera = np.stack([(u - cx) / scene.focal_px, (v - cy) / scene.focal_px, np.ones_like(u)], axis=-1)
    rays = rays_camera @ R.T
    # Ground: fixed-point iterations on t for an undulating surface (exact in one step for a plane).
    t_ground = np.full(u.shape, np.inf)
    down = rays[..., 2] < -1e-9
    t = np.where(down, (GROUND_Z - origin[2]) / np.where(down, rays[..., 2], -1.0), np.inf)
    for _ in range(8 if scene.undulation_m else 1):
        hit = origin + t[..., None] * rays
        gz = ground_z(scene, hit[..., 0], hit[..., 1])
        t = np.where(down, (gz - origin[2]) / np.where(down, rays[..., 2], -1.0), np.inf)
    t_ground = np.where(down & (t > 0), t, np.inf)
    best_t, best_id = t_ground.copy(), np.zeros(u.shape, dtype=np.int32)
    for index, rock in enumerate(scene.rocks, start=1):
        Rr = _rock_rotation(rock)
        centre = _rock_centre(rock, scene)
        scale = np.asarray(rock.semi_axes)
        o = (Rr.T @ (origin - centre)) / scale
        d = (rays @ Rr) / scale
        a = (d * d).sum(-1)
        b = 2 * (d * o).sum(-1)
        c = o @ o - 1.0
        disc = b * b - 4 * a * c
        ok = disc > 0
        t_rock = np.where(ok, (-b - np.sqrt(np.where(ok, disc, 0.0))) / (2 * a), np.inf)
        t_rock = np.where(t_rock > 0, t_rock, np.inf)
        closer = t_rock < best_t
        best_t = np.where(closer, t_rock, best_t)
        best_id = np.where(closer, index, best_id)
    hit = origin + best_t[..., None] * rays
    finite = np.isfinite(best_t)
    hit[~finite] = np.nan
    shade = np.full(u.shape, 0.0)
    tex = _texture(np.where(finite[..., None], hit, 0.0))
    shade[finite] = tex[finite]
    albedo = np.ones(u.shape)
    for index, rock in enumerate(scene.rocks, start=1):
        albedo[best_id == index] = rock.albedo / 0.5
    for shadow in scene.shadows:
        inside = (hit[..., 0] - shadow.centre_xy[0]) ** 2 + (hit[..., 1] - shadow.centre_xy[1]) ** 2 < shadow.radius**2
        albedo[inside & (best_id == 0)] *= shadow.darkness
    image = np.clip(255 * shade * albedo * 0.9, 0, 255)
    image[~finite] = 20.0  # sky
    return hit, best_id, image


def rock_truth(rock: Ellipsoid, scene: Scene) -> dict:
    """Footprint (min-area rectangle of the exposed part's horizontal outline) and the exposed volume centroid."""
    a, b, c = rock.semi_axes
    centre = _rock_centre(rock, scene)
    ground = float(ground_z(scene, *rock.centre_xy))
    below = ground - centre[2]  # how far the ground is above the centre
    scale = np.sqrt(max(0.0, 1 - (below / c) ** 2)) if below > 0 else 1.0
    n = 61
    g = np.linspace(-1, 1, n)
    X, Y, Z = np.meshgrid(g * a, g * b, g * c, indexing="ij")
    inside = (X / a) ** 2 + (Y / b) ** 2 + (Z / c) ** 2 <= 1
    local = np.stack([X[inside], Y[inside], Z[inside]], axis=-1)
    world = local @ _rock_rotation(rock).T + centre
    world = world[world[:, 2] >= ground_z(scene, world[:, 0], world[:, 1])]
    top = centre[2] + c
    return {
        "centroid_arm_m": world.mean(axis=0),
        "length_m": 2 * max(a, b) * scale,
        "width_m": 2 * min(a, b) * scale,
        "footprint_area_m2": 4 * a * b * scale**2,
        "height_m": top - ground,
    }


def build(scene: Scene, root: Path | None = None, disparity_noise_px: float = 0.0, seed: int = 0):
    """The scene as a Reconstruction (exact points, or with Gaussian disparity noise) plus per-rock truth and labels."""
    T = camera_pose(scene)
    R, origin = T[:3, :3], T[:3, 3]
    hit_left, labels, left = _cast(scene, origin, R)
    _, _, right = _cast(scene, origin + R[:, 0] * scene.baseline_m, R)
    points_camera = (hit_left - origin) @ R
    z = points_camera[..., 2]
    disparity = scene.focal_px * scene.baseline_m / z
    if disparity_noise_px:
        disparity = disparity + np.random.default_rng(seed).normal(0, disparity_noise_px, disparity.shape)
        z = scene.focal_px * scene.baseline_m / disparity
        cx, cy = (scene.width - 1) / 2, (scene.height - 1) / 2
        u, v = np.meshgrid(np.arange(scene.width), np.arange(scene.height))
        points_camera = np.stack([(u - cx) * z / scene.focal_px, (v - cy) * z / scene.focal_px, z], axis=-1)
    intrinsics = Intrinsics(scene.focal_px, scene.focal_px, (scene.width - 1) / 2, (scene.height - 1) / 2)
    dataset = Dataset(
        name="synthetic", kind="stereo", root=root or Path("."), intrinsics=intrinsics,
        image_size=(scene.width, scene.height), baseline_m=scene.baseline_m,
        min_disparity=0, num_disparities=64,
        arm=ArmConfig(reach_m=scene.reach_m, T_arm_from_camera=T),
        science=tuple(ScienceEntry(pixel=p, sv=sv) for p, sv in scene.science),
    )
    rgb = lambda image: np.repeat(image.astype(np.uint8)[..., None], 3, axis=2)  # noqa: E731
    rec = Reconstruction(
        dataset=dataset, left=rgb(left), right=rgb(right), intrinsics=intrinsics, baseline_m=scene.baseline_m,
        doffs=0.0, disparity=disparity.astype(np.float32), points_camera=points_camera.astype(np.float32),
        T_arm_from_camera=T,
    )
    truth = [rock_truth(rock, scene) | {"id": i} for i, rock in enumerate(scene.rocks, start=1)]
    return rec, truth, labels


def three_rocks(**kwargs) -> Scene:
    return Scene(rocks=[
        Ellipsoid((-0.35, 1.0), (0.10, 0.07, 0.07), yaw_deg=20),
        Ellipsoid((0.05, 1.25), (0.14, 0.09, 0.08), yaw_deg=-35),
        Ellipsoid((0.40, 0.85), (0.07, 0.06, 0.05), yaw_deg=60),
    ], **kwargs)


# ---------------------------------------------------------------- tests of the builder itself


def test_points_follow_the_pinhole_model_and_the_disparity():
    rec, _, labels = build(three_rocks())
    z = rec.points_camera[..., 2]
    fx, cx = rec.intrinsics.fx, rec.intrinsics.cx
    u = np.arange(rec.left.shape[1])[None, :]
    finite = np.isfinite(z)
    assert finite.mean() > 0.5
    np.testing.assert_allclose(rec.points_camera[..., 0][finite], ((u - cx) * z / fx)[finite], atol=1e-4)
    np.testing.assert_allclose(rec.disparity[finite], (fx * rec.baseline_m / z)[finite], rtol=1e-5)
    assert set(np.unique(labels)) == {0, 1, 2, 3}


def test_the_right_image_is_the_left_shifted_by_the_disparity():
    rec, _, labels = build(three_rocks())
    left = rec.left[..., 0].astype(float)
    right = rec.right[..., 0].astype(float)
    v, u = 150, 160
    d = rec.disparity[v, u]
    assert labels[v, u] == 0 and 5 < d < 60
    window = left[v - 3:v + 4, u - 3:u + 4]
    x = int(round(u - d))
    errors = [np.abs(window - right[v - 3:v + 4, x + s - 3:x + s + 4]).mean() for s in range(-4, 5)]
    assert int(np.argmin(errors)) == 4


def test_truth_footprint_of_a_rock_half_above_ground():
    rock = Ellipsoid((0.0, 1.0), (0.1, 0.05, 0.05), sink=0.0)
    truth = rock_truth(rock, Scene(rocks=[rock]))
    assert truth["footprint_area_m2"] == np.float64(4 * 0.1 * 0.05)
    # centroid of a half ellipsoid: 3/8 of c above the base
    assert abs(truth["centroid_arm_m"][2] - (GROUND_Z + 3 / 8 * 0.05)) < 2e-3
