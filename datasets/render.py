"""Rendered rock scenes with exact ground truth: procedural rocks on undulating ground, ray cast on the CPU.

A scene is a mast camera (or K of them) looking forward and down at rocks scattered around a robot arm's reach.
Rendering uses Open3D's `RaycastingScene`: one ray per pixel, Lambertian shading under a sun with cast shadows
(shadow rays), a view-independent solid texture (3-D value noise of the world position, so stereo matching and
SIFT find the same surface detail from every view) and Gaussian sensor noise. Output (datasets/README.md):
dataset.toml, left.png, right.png (or images/ + sparse/0 for K views), truth.json, labels.png, disparity_true.pfm.

Frames. World W: metres, Z up, Y forward, X right, origin on the nominal ground below the arm's shoulder. The
arm frame is W shifted up to the shoulder (T_arm_from_world is a pure translation). Cameras: OpenCV
(x right, y down, z forward). Every random choice comes from `numpy.random.default_rng(seed)`, so a seed gives
the same files byte for byte.

Each rock is star-shaped about its centre: its surface is r(u) * u for unit directions u in the rock's frame,
r = an ellipsoid's radius, modulated by smooth bumps and clipped by a few planes (fracture faces). That makes
the inside test exact, so the truth (exposed-part centroid, footprint rectangle, height) comes from the shape
itself rather than from the rendered pixels.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from datasets.colmap_text import KnownView, write_colmap_text_model
from datasets.errors import DatasetError
from datasets.load import read_document
from datasets.pfm import write_pfm

SV_RANGE = (20, 130)
# Gaussian sensor noise of the rendered images, grey levels (8 bit).
SENSOR_NOISE_SIGMA = 1.6


@dataclass(frozen=True)
class SceneSpec:
    """What to render: the seed decides everything else."""

    name: str
    seed: int
    reach_m: float = 2.3
    views: int = 0
    """0: a rectified stereo pair; K >= 2: K views with known poses (a 'colmap' dataset)."""
    rocks: int | None = None
    """Number of rocks; None: drawn from the seed (7..11)."""
    width: int = 1024
    height: int = 768


@dataclass(frozen=True)
class Rig:
    """Camera mast and arm geometry, world frame (metres, degrees)."""

    fx: float
    baseline_m: float
    camera_height_m: float
    camera_behind_m: float
    """How far behind the arm's shoulder (along -Y) the left camera sits."""
    pitch_deg: float
    arm_height_m: float
    rock_diameter_m: tuple[float, float]
    in_reach_m: tuple[float, float]
    """Horizontal distance from the shoulder at which rocks meant to be in reach are placed."""
    beyond_m: tuple[float, float]


def rig_for(reach_m: float, width: int) -> Rig:
    """The mast for a reach: an MSL-like rover for 2.3 m, a lab bench (the paper's Schunk arm) for 1.0 m.

    fx is 1000 px at 1024 px width (a 54 deg horizontal field of view) and scales with the width.
    The 2.3 m rig uses a Navcam-like 0.42 m baseline, the 1.0 m rig 0.30 m; near rocks reach about
    220 px (2.3 m rig) and 280 px (1.0 m rig) of disparity, the scale of real rover stereo.
    """
    fx = 1000.0 * width / 1024.0
    if reach_m >= 1.6:
        return Rig(fx=fx, baseline_m=0.42, camera_height_m=1.9, camera_behind_m=0.6, pitch_deg=45.0,
                   arm_height_m=0.8, rock_diameter_m=(0.10, 0.50),
                   in_reach_m=(0.55, min(2.0, 0.92 * reach_m)), beyond_m=(reach_m + 0.15, reach_m + 1.1))
    return Rig(fx=fx, baseline_m=0.30, camera_height_m=1.1, camera_behind_m=0.35, pitch_deg=50.0,
               arm_height_m=0.45, rock_diameter_m=(0.06, 0.30),
               in_reach_m=(0.3, 0.85 * reach_m), beyond_m=(reach_m + 0.1, reach_m + 0.55))


# ----------------------------------------------------------------------------------------------- ground
@dataclass(frozen=True)
class Ground:
    """z = h(x, y): a gentle tilt plus five long sine waves (wavelengths 0.8..4 m, amplitudes up to 2.4 cm).

    Over a rover scene the ground departs from its best plane by several cm (peak to peak): undulating,
    yet rocks 3..25 cm high still stand out of it.
    """

    slope: np.ndarray
    waves: np.ndarray
    """(n, 4): kx, ky, amplitude, phase."""

    @staticmethod
    def random(rng: np.random.Generator) -> Ground:
        slope = rng.normal(0.0, 0.02, size=2)
        n = 5
        wavelength = rng.uniform(0.8, 4.0, size=n)
        angle = rng.uniform(0, 2 * np.pi, size=n)
        k = 2 * np.pi / wavelength
        amplitude = rng.uniform(0.003, 0.012, size=n) * wavelength / 2.0
        waves = np.stack([k * np.cos(angle), k * np.sin(angle), amplitude, rng.uniform(0, 2 * np.pi, n)], axis=1)
        return Ground(slope=slope, waves=waves)

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        z = self.slope[0] * x + self.slope[1] * y
        for kx, ky, amplitude, phase in self.waves:
            z = z + amplitude * np.sin(kx * x + ky * y + phase)
        return z

    def mesh(self, x_range, y_range, step: float) -> tuple[np.ndarray, np.ndarray]:
        xs = np.arange(x_range[0], x_range[1] + step / 2, step)
        ys = np.arange(y_range[0], y_range[1] + step / 2, step)
        gx, gy = np.meshgrid(xs, ys)
        vertices = np.stack([gx, gy, self.height(gx, gy)], axis=-1).reshape(-1, 3)
        nx = len(xs)
        i, j = np.meshgrid(np.arange(len(ys) - 1), np.arange(nx - 1), indexing="ij")
        a = (i * nx + j).ravel()
        b, c, d = a + 1, a + nx, a + nx + 1
        triangles = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
        return vertices, triangles


# ------------------------------------------------------------------------------------------------- rocks
@dataclass
class Rock:
    id: int
    centre: np.ndarray
    rotation: np.ndarray
    """rock frame -> world."""
    axes: np.ndarray
    bump_directions: np.ndarray
    bump_amplitudes: np.ndarray
    bump_widths: np.ndarray
    cut_normals: np.ndarray
    cut_fractions: np.ndarray
    albedo: np.ndarray
    sv: int
    cut_offsets: np.ndarray = field(default=None)

    @staticmethod
    def random(rock_id: int, diameter: float, rng: np.random.Generator) -> Rock:
        a = diameter / 2.0
        axes = np.array([a, a * rng.uniform(0.55, 1.0), a * rng.uniform(0.35, 0.8)])
        k = int(rng.integers(4, 9))
        directions = _unit(rng.normal(size=(k, 3)))
        cuts = int(rng.integers(2, 6))
        normals = _unit(rng.normal(size=(cuts, 3)))
        normals[:, 2] = np.abs(normals[:, 2]) * 0.6 + normals[:, 2] * 0.4  # fracture faces mostly on the top
        normals = _unit(normals)
        tone = rng.uniform(0.22, 0.7)
        tint = np.array([1.0, rng.uniform(0.8, 0.95), rng.uniform(0.6, 0.9)])
        rock = Rock(
            id=rock_id, centre=np.zeros(3), rotation=np.eye(3), axes=axes,
            bump_directions=directions, bump_amplitudes=rng.uniform(-0.15, 0.2, size=k),
            bump_widths=rng.uniform(0.15, 0.5, size=k), cut_normals=normals,
            cut_fractions=rng.uniform(0.72, 0.95, size=cuts), albedo=np.clip(tone * tint, 0.05, 0.95),
            sv=int(rng.integers(SV_RANGE[0], SV_RANGE[1] + 1)),
        )
        rock.cut_offsets = rock.cut_fractions * rock._smooth_radius(normals)
        return rock

    def _smooth_radius(self, u: np.ndarray) -> np.ndarray:
        r = 1.0 / np.sqrt(((u / self.axes) ** 2).sum(axis=1))
        cos = u @ self.bump_directions.T
        bumps = (self.bump_amplitudes * np.exp((cos - 1.0) / self.bump_widths)).sum(axis=1)
        return r * (1.0 + bumps)

    def radius(self, u: np.ndarray) -> np.ndarray:
        """Surface radius along unit directions u (N, 3) of the rock frame."""
        r = self._smooth_radius(u)
        cos = u @ self.cut_normals.T
        with np.errstate(divide="ignore"):
            limits = np.where(cos > 1e-6, self.cut_offsets / np.maximum(cos, 1e-6), np.inf)
        return np.minimum(r, limits.min(axis=1))

    def surface(self, directions: np.ndarray) -> np.ndarray:
        """World points of the surface along rock-frame unit directions."""
        return self.centre + (directions * self.radius(directions)[:, None]) @ self.rotation.T

    def inside(self, points: np.ndarray) -> np.ndarray:
        q = (points - self.centre) @ self.rotation
        norm = np.linalg.norm(q, axis=1)
        u = q / np.maximum(norm, 1e-12)[:, None]
        return norm < self.radius(u)

    @property
    def bounding_radius(self) -> float:
        return float(self.axes.max() * 1.25)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_SPHERES: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _unit_sphere(resolution: int) -> tuple[np.ndarray, np.ndarray]:
    if resolution not in _SPHERES:
        import open3d as o3d

        sphere = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=resolution)
        _SPHERES[resolution] = (np.asarray(sphere.vertices).copy(), np.asarray(sphere.triangles).copy())
    return _SPHERES[resolution]


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(_unit(axis) * angle).as_matrix()


# ------------------------------------------------------------------------------------------------ camera
@dataclass(frozen=True)
class Camera:
    K: np.ndarray
    R_world_from_camera: np.ndarray
    centre: np.ndarray
    width: int
    height: int

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        camera = (points_world - self.centre) @ self.R_world_from_camera
        z = camera[:, 2]
        uv = (camera @ self.K.T)[:, :2] / z[:, None]
        return uv, z

    def rays(self) -> np.ndarray:
        """(H, W, 6) float32 rays; each direction has camera-z = 1, so the hit distance is the depth z."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        fx, fy, cx, cy = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2]
        directions = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1) @ self.R_world_from_camera.T
        origins = np.broadcast_to(self.centre, directions.shape)
        return np.concatenate([origins, directions], axis=-1).astype(np.float32)

    @property
    def T_world_from_camera(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.R_world_from_camera
        T[:3, 3] = self.centre
        return T


def _look(pitch_deg: float, yaw_deg: float = 0.0) -> np.ndarray:
    """Camera axes (columns x right, y down, z forward) in the world, pitched down, yawed towards +X."""
    p, y = math.radians(pitch_deg), math.radians(yaw_deg)
    forward = np.array([math.sin(y) * math.cos(p), math.cos(y) * math.cos(p), -math.sin(p)])
    return _axes_from_forward(forward)


def _axes_from_forward(forward: np.ndarray) -> np.ndarray:
    z = _unit(forward)
    x = _unit(np.cross(z, [0.0, 0.0, 1.0]))
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


# ------------------------------------------------------------------------------------------------ texture
class SolidTexture:
    """Value noise of the world position, several octaves, each a random periodic lattice (trilinear)."""

    def __init__(self, rng: np.random.Generator, cells_m: tuple[float, ...], weights: tuple[float, ...], size=48):
        self.cells = cells_m
        self.weights = np.asarray(weights) / np.sum(weights)
        self.grids = [rng.random((size, size, size)).astype(np.float32) for _ in cells_m]
        # A random rotation per octave keeps the lattices' axes (and periods) from lining up.
        self.rotations = [_rotation_about(rng.normal(size=3), rng.uniform(0, np.pi)) for _ in cells_m]

    def __call__(self, points: np.ndarray) -> np.ndarray:
        from scipy.ndimage import map_coordinates

        total = np.zeros(len(points), dtype=np.float32)
        columns = np.ascontiguousarray(points.T)
        for cell, weight, grid, rotation in zip(self.cells, self.weights, self.grids, self.rotations):
            coordinates = (rotation / cell) @ columns  # (3, N), contiguous as map_coordinates wants it
            total += weight * map_coordinates(grid, coordinates, order=1, mode="grid-wrap", output=np.float32)
        return total


# ------------------------------------------------------------------------------------------------- scene
@dataclass
class Scene:
    spec: SceneSpec
    rig: Rig
    ground: Ground
    rocks: list[Rock]
    cameras: list[Camera]
    sun: np.ndarray
    arm_base: np.ndarray
    touching: list[tuple[int, int]]

    @property
    def T_arm_from_world(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = -self.arm_base
        return T


def build_scene(spec: SceneSpec) -> Scene:
    """Draw everything about a scene from its seed (no rendering yet)."""
    rng = np.random.default_rng(spec.seed)
    rig = rig_for(spec.reach_m, spec.width)
    ground = Ground.random(rng)
    arm_base = np.array([0.0, 0.0, rig.arm_height_m])
    K = np.array([[rig.fx, 0, (spec.width - 1) / 2.0], [0, rig.fx, (spec.height - 1) / 2.0], [0, 0, 1.0]])
    # The left camera of the pair sits half a baseline left of the mast's centre line.
    left_centre = np.array([-rig.baseline_m / 2, -rig.camera_behind_m, rig.camera_height_m])
    axes = _look(rig.pitch_deg + rng.uniform(-2, 2), rng.uniform(-4, 4))
    if spec.views >= 2:
        cameras = _ring_cameras(spec, rig, K, left_centre, axes, rng)
    else:
        cameras = [Camera(K, axes, left_centre, spec.width, spec.height),
                   Camera(K, axes, left_centre + rig.baseline_m * axes[:, 0], spec.width, spec.height)]
    reference = cameras[len(cameras) // 2] if spec.views >= 2 else cameras[0]
    count = spec.rocks if spec.rocks is not None else int(rng.integers(7, 12))
    rocks, touching = _place_rocks(count, rig, ground, arm_base, reference, rng)
    elevation = math.radians(rng.uniform(30, 60))
    azimuth = rng.uniform(0, 2 * np.pi)
    sun = np.array([math.cos(elevation) * math.sin(azimuth), math.cos(elevation) * math.cos(azimuth),
                    math.sin(elevation)])
    return Scene(spec, rig, ground, rocks, cameras, sun, arm_base, touching)


def _ring_cameras(spec, rig, K, left_centre, axes, rng) -> list[Camera]:
    """K views from a mast moving sideways along a gentle arc, all looking at the same ground point."""
    target = left_centre + axes[:, 2] * (left_centre[2] / max(-axes[2, 2], 0.2))
    cameras = []
    for i in range(spec.views):
        offset = (i - (spec.views - 1) / 2) * 0.12
        centre = left_centre + np.array([offset, 0.03 * offset ** 2 / 0.12, 0.02 * math.sin(3.0 * i)])
        centre = centre + rng.normal(0, 0.005, size=3)
        cameras.append(Camera(K, _axes_from_forward(target - centre), centre, spec.width, spec.height))
    return cameras


def _place_rocks(count, rig, ground, arm_base, camera, rng) -> tuple[list[Rock], list[tuple[int, int]]]:
    """Rocks mostly within reach (about 60 %), some beyond, all inside the reference image, mostly apart."""
    rocks: list[Rock] = []
    discs: list[tuple[np.ndarray, float, np.ndarray, float]] = []  # world xy, radius, image uv, image radius
    touching: list[tuple[int, int]] = []
    want_touching = rng.random() < 0.6 and count >= 4
    low, high = np.log(rig.rock_diameter_m[0]), np.log(rig.rock_diameter_m[1])
    in_reach_count = int(math.ceil(0.6 * count))
    plan = rng.permutation([True] * in_reach_count + [False] * (count - in_reach_count))
    attempts = 0
    while len(rocks) < count and attempts < 300 * count:
        attempts += 1
        rock_id = len(rocks) + 1
        in_reach = bool(plan[len(rocks)])
        distance = rng.uniform(*(rig.in_reach_m if in_reach else rig.beyond_m))
        bearing = rng.uniform(-0.7, 0.7)
        diameter = float(np.exp(rng.uniform(low, high)))
        partner = None
        if want_touching and not touching and len(rocks) >= 2 and rng.random() < 0.5:
            partner = int(rng.integers(0, len(rocks)))
        rock = Rock.random(rock_id, diameter, rng)
        if partner is not None:
            other_xy, other_radius = discs[partner][0], discs[partner][1]
            direction = rng.uniform(0, 2 * np.pi)
            xy = other_xy + (other_radius + rock.axes[0]) * 0.92 * np.array([math.cos(direction), math.sin(direction)])
        else:
            xy = np.array([math.sin(bearing) * distance, math.cos(bearing) * distance]) + arm_base[:2]
        radius = rock.axes[0]
        yaw = rng.uniform(0, 2 * np.pi)
        tilt = _rotation_about(np.array([rng.normal(), rng.normal(), 0.0]), rng.uniform(0, math.radians(15)))
        rock.rotation = tilt @ _rotation_about(np.array([0.0, 0.0, 1.0]), yaw)
        buried = rng.uniform(0.3, 0.6) if rng.random() < 0.3 else rng.uniform(0.06, 0.2)
        ring = xy + radius * _fibonacci_sphere(24)[:, :2]
        base = float(min(ground.height(*xy), ground.height(ring[:, 0], ring[:, 1]).min()))
        rock.centre = np.array([xy[0], xy[1], base + rock.axes[2] * (1 - 2 * buried)])
        uv, z = camera.project(rock.centre[None])
        if z[0] <= 0.2:
            continue
        pixel_radius = camera.K[0, 0] * rock.bounding_radius / z[0]
        margin = pixel_radius + 6
        if not (margin <= uv[0, 0] <= camera.width - 1 - margin and margin <= uv[0, 1] <= camera.height - 1 - margin):
            continue
        clear = True
        for index, (other_xy, other_radius, other_uv, other_pixel_radius) in enumerate(discs):
            if index == partner:
                continue
            if np.linalg.norm(xy - other_xy) < radius + other_radius + 0.06:
                clear = False
            if np.linalg.norm(uv[0] - other_uv) < 0.9 * (pixel_radius + other_pixel_radius) + 4:
                clear = False
        if not clear:
            continue
        if partner is not None:
            touching.append((rocks[partner].id, rock_id))
        rocks.append(rock)
        discs.append((xy, radius, uv[0], pixel_radius))
    return rocks, touching


# ---------------------------------------------------------------------------------------------- rendering
class Renderer:
    """The scene's meshes in one RaycastingScene; `render(camera)` gives image, depth, labels."""

    def __init__(self, scene: Scene, rng: np.random.Generator):
        import open3d as o3d

        self.scene = scene
        x_extent = 7.0 if scene.rig.camera_height_m > 1.5 else 4.0
        y_far = 9.0 if scene.rig.camera_height_m > 1.5 else 5.0
        vertices, triangles = scene.ground.mesh((-x_extent, x_extent), (-1.5, y_far), 0.04)
        labels = [np.zeros(len(triangles), dtype=np.int32)]
        all_vertices, all_triangles = [vertices], [triangles]
        offset = len(vertices)
        for rock in scene.rocks:
            resolution = 28 if rock.axes[0] > 0.12 else 18
            directions, rock_triangles = _unit_sphere(resolution)
            all_vertices.append(rock.surface(directions))
            all_triangles.append(rock_triangles + offset)
            labels.append(np.full(len(rock_triangles), rock.id, dtype=np.int32))
            offset += len(directions)
        legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.concatenate(all_vertices)),
                                           o3d.utility.Vector3iVector(np.concatenate(all_triangles)))
        legacy.compute_vertex_normals()
        self.triangles = np.asarray(legacy.triangles)
        self.vertex_normals = np.asarray(legacy.vertex_normals)
        self.triangle_labels = np.concatenate(labels)
        self.raycaster = o3d.t.geometry.RaycastingScene()
        self.raycaster.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(legacy))
        self.ground_texture = SolidTexture(rng, (0.006, 0.017, 0.05, 0.21), (1.0, 0.9, 0.6, 0.5))
        self.rock_texture = SolidTexture(rng, (0.005, 0.013, 0.04), (1.0, 0.8, 0.6))
        self.ground_albedo = np.array([0.56, 0.40, 0.28]) * rng.uniform(0.85, 1.1)
        self.rock_albedo = np.zeros((len(scene.rocks) + 1, 3))
        for rock in scene.rocks:
            self.rock_albedo[rock.id] = rock.albedo
        self.noise_sigma = SENSOR_NOISE_SIGMA

    def render(self, camera: Camera, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """uint8 RGB image, float32 depth (camera z, inf where nothing is hit), uint16 labels."""
        import open3d as o3d

        rays = camera.rays().reshape(-1, 6)
        hits = self.raycaster.cast_rays(o3d.core.Tensor(rays))
        t = hits["t_hit"].numpy().astype(np.float64)
        hit = np.isfinite(t)
        primitive = hits["primitive_ids"].numpy().astype(np.int64)
        uvs = hits["primitive_uvs"].numpy().astype(np.float64)
        face_normals = hits["primitive_normals"].numpy().astype(np.float64)
        labels = np.zeros(len(t), dtype=np.uint16)
        colour = np.zeros((len(t), 3))
        index = np.flatnonzero(hit)
        tri = self.triangles[primitive[index]]
        u, v = uvs[index, 0:1], uvs[index, 1:2]
        normals = _unit((1 - u - v) * self.vertex_normals[tri[:, 0]] + u * self.vertex_normals[tri[:, 1]]
                        + v * self.vertex_normals[tri[:, 2]])
        points = rays[index, :3].astype(np.float64) + t[index, None] * rays[index, 3:].astype(np.float64)
        label = self.triangle_labels[primitive[index]]
        labels[index] = label
        # Shadow rays towards the sun, started just off the surface along its geometric normal.
        geometric = face_normals[index]
        origins = points + 2e-3 * geometric
        shadow_rays = np.concatenate([origins, np.broadcast_to(self.scene.sun, origins.shape)], axis=1)
        shadowed = self.raycaster.test_occlusions(o3d.core.Tensor(shadow_rays.astype(np.float32)), tnear=1e-3)
        lit = ~shadowed.numpy().astype(bool)
        direct = np.clip(normals @ self.scene.sun, 0.0, None) * lit
        ambient = 0.22 + 0.08 * np.clip(normals[:, 2], 0.0, 1.0)
        is_rock = label > 0
        texture = np.empty(len(index))
        texture[~is_rock] = 0.45 + 1.1 * (self.ground_texture(points[~is_rock]) - 0.5)
        texture[is_rock] = 0.4 + 1.3 * (self.rock_texture(points[is_rock]) - 0.5)
        albedo = np.where(is_rock[:, None], self.rock_albedo[label], self.ground_albedo) * np.clip(texture, 0.05, None)[:, None]
        colour[index] = albedo * (ambient + 0.95 * direct)[:, None]
        image = 255.0 * np.clip(colour, 0.0, 1.0) ** (1 / 2.2)
        image += rng.normal(0.0, self.noise_sigma, size=image.shape)
        image = np.clip(np.round(image), 0, 255).astype(np.uint8).reshape(camera.height, camera.width, 3)
        depth = np.where(hit, t, np.inf).astype(np.float32).reshape(camera.height, camera.width)
        return image, depth, labels.reshape(camera.height, camera.width)


# ------------------------------------------------------------------------------------------------- truth
def rock_truth(rock: Rock, ground: Ground, rng: np.random.Generator, surface_samples: int = 20000,
               grid: int = 40) -> dict:
    """Exposed (above-ground) part: volume centroid, footprint rectangle on the local ground plane, height."""
    import cv2

    directions = _fibonacci_sphere(surface_samples)
    surface = rock.surface(directions)
    above = surface[:, 2] > ground.height(surface[:, 0], surface[:, 1])
    exposed_surface = surface[above]
    # Local ground plane: least squares over a disc around the rock.
    disc = rock.centre[:2] + 1.3 * rock.bounding_radius * np.sqrt(rng.random((400, 1))) * _unit(rng.normal(size=(400, 2)))
    A = np.column_stack([disc, np.ones(len(disc))])
    a, b, c = np.linalg.lstsq(A, ground.height(disc[:, 0], disc[:, 1]), rcond=None)[0]
    normal = _unit(np.array([-a, -b, 1.0]))
    origin = np.array([0.0, 0.0, c])
    e1 = _unit(np.cross([0.0, 1.0, 0.0], normal))
    e2 = np.cross(normal, e1)
    # Volume centroid of the exposed part from a regular grid (exact inside test).
    r = rock.bounding_radius
    axis = np.linspace(-r, r, grid)
    gx, gy, gz = np.meshgrid(axis, axis, axis, indexing="ij")
    cells = rock.centre + np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    keep = rock.inside(cells)
    cells = cells[keep]
    cells = cells[cells[:, 2] > ground.height(cells[:, 0], cells[:, 1])]
    points = np.concatenate([exposed_surface, cells])
    relative = points - origin
    footprint = np.stack([relative @ e1, relative @ e2], axis=1).astype(np.float32)
    (_, _), (side_a, side_b), _ = cv2.minAreaRect(cv2.convexHull(footprint))
    length, width = max(side_a, side_b), min(side_a, side_b)
    height = float((relative @ normal).max())
    return {
        "centroid_world_m": cells.mean(axis=0) if len(cells) else exposed_surface.mean(axis=0),
        "length_m": float(length), "width_m": float(width), "height_m": height,
        "footprint_area_m2": float(length * width),
        "buried_fraction_of_volume": float(1.0 - len(cells) / max(int(keep.sum()), 1)),
    }


def _interior_pixel(mask: np.ndarray) -> tuple[int, int]:
    """The visible pixel farthest from the silhouette's edge (a safe place to say 'this rock')."""
    import cv2

    distance = cv2.distanceTransform(np.pad(mask, 1).astype(np.uint8), cv2.DIST_L2, 5)[1:-1, 1:-1]
    v, u = np.unravel_index(int(np.argmax(distance)), distance.shape)
    return int(u), int(v)


# ------------------------------------------------------------------------------------------------ output
def _matrix_toml(T: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v) + 0.0:.9g}" for v in np.asarray(T).ravel()) + "]"  # + 0.0: no "-0"


def render_scene(spec: SceneSpec, out_dir: str | Path, *, overwrite: bool = True,
                 noise_seed: int | None = None) -> Path:
    """Render one scene into out_dir (a folder, created; written whole or not at all). Returns it.

    noise_seed: draw the images' sensor noise from this seed instead of the scene's own: the same scene, truth
    and noise level, another realisation of the noise (None: the shipped images).
    """
    import cv2

    out_dir = Path(out_dir)
    if spec.views == 1 or spec.views < 0:
        raise ValueError("views must be 0 (a stereo pair) or at least 2")
    scene = build_scene(spec)
    rng = np.random.default_rng([spec.seed, 1])
    renderer = Renderer(scene, rng)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=out_dir.parent, prefix=f".{out_dir.name}."))
    try:
        multi = spec.views >= 2
        reference_index = len(scene.cameras) // 2 if multi else 0
        reference = scene.cameras[reference_index]
        noise_rng = rng if noise_seed is None else np.random.default_rng([spec.seed, 3, int(noise_seed)])
        renders = []
        for camera in scene.cameras:
            renders.append(renderer.render(camera, noise_rng))
        image_names = []
        if multi:
            (work / "images").mkdir()
            for i, (image, _, _) in enumerate(renders):
                name = f"images/{i:03d}.png"
                cv2.imwrite(str(work / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
                image_names.append(name)
        else:
            cv2.imwrite(str(work / "left.png"), cv2.cvtColor(renders[0][0], cv2.COLOR_RGB2BGR))
            cv2.imwrite(str(work / "right.png"), cv2.cvtColor(renders[1][0], cv2.COLOR_RGB2BGR))
        _, depth, labels = renders[reference_index]
        cv2.imwrite(str(work / "labels.png"), labels)
        if not multi:
            with np.errstate(divide="ignore"):
                disparity = np.where(np.isfinite(depth), scene.rig.fx * scene.rig.baseline_m / depth, np.nan)
            write_pfm(work / "disparity_true.pfm", disparity.astype(np.float32))
        T_arm_from_world = scene.T_arm_from_world
        T_arm_from_camera = T_arm_from_world @ reference.T_world_from_camera
        truth_rocks = []
        truth_rng = np.random.default_rng([spec.seed, 2])
        for rock in scene.rocks:
            mask = labels == rock.id
            visible = int(mask.sum())
            if visible == 0:
                continue
            geometry = rock_truth(rock, scene.ground, truth_rng)
            centroid_arm = (T_arm_from_world @ np.append(geometry["centroid_world_m"], 1.0))[:3]
            length, width = round(geometry["length_m"], 6), round(geometry["width_m"], 6)
            truth_rocks.append({
                "id": rock.id, "pixel": list(_interior_pixel(mask)),
                "centroid_arm_m": [round(float(x), 6) for x in centroid_arm],
                "length_m": length, "width_m": width, "height_m": round(geometry["height_m"], 6),
                "footprint_area_m2": length * width, "sv": rock.sv,
                "visible_pixels": visible,
                "distance_from_arm_cm": round(float(np.linalg.norm(centroid_arm)) * 100, 2),
                "within_reach": bool(np.linalg.norm(centroid_arm) <= spec.reach_m),
                "buried_fraction_of_volume": round(geometry["buried_fraction_of_volume"], 4),
                "touches": sorted({b for a, b in scene.touching if a == rock.id}
                                  | {a for a, b in scene.touching if b == rock.id}),
            })
        (work / "truth.json").write_text(json.dumps({
            "scene": spec.name, "seed": spec.seed, "reach_m": spec.reach_m,
            "frames": "centroid_arm_m in the arm frame (m): origin at the shoulder, +Y forward, +X right, +Z up",
            "sun_direction_world": [round(float(x), 6) for x in scene.sun],
            "rocks": truth_rocks,
        }, indent=1) + "\n")
        if multi:
            views = []
            for camera, name in zip(scene.cameras, image_names):
                R = camera.R_world_from_camera.T
                views.append(KnownView(name, camera.K, R, -R @ camera.centre, camera.width, camera.height))
            write_colmap_text_model(work / "sparse" / "0", views)
        (work / "dataset.toml").write_text(_dataset_toml(spec, scene, T_arm_from_camera, T_arm_from_world,
                                                         image_names, reference_index, truth_rocks))
        if out_dir.exists():
            if not overwrite:
                raise FileExistsError(out_dir)
            shutil.rmtree(out_dir)
        os.replace(work, out_dir)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return out_dir


def _dataset_toml(spec, scene, T_arm_from_camera, T_arm_from_world, image_names, reference_index, truth_rocks):
    rig, camera = scene.rig, scene.cameras[reference_index]
    K = camera.K
    lines = [
        f"# Rendered by datasets/render.py (seed {spec.seed}); regenerate with `make datasets`. Truth: truth.json.",
        f'name = "{spec.name}"',
        f'kind = "{"colmap" if image_names else "stereo"}"',
        "",
        "[camera]",
    ]
    if image_names:
        baseline_index = reference_index + 1
        baseline = float(np.linalg.norm(scene.cameras[baseline_index].centre - camera.centre))
        lines += [
            'images = "images"',
            f'reference_image = "{image_names[reference_index]}"',
            f"fx = {float(K[0, 0])!r}", f"fy = {float(K[1, 1])!r}", f"cx = {float(K[0, 2])!r}", f"cy = {float(K[1, 2])!r}",
            'model = "sparse/0"                 # the true poses (COLMAP text model)',
            f'baseline_image = "{image_names[baseline_index]}"',
            f"baseline_m = {baseline:.9g}",
        ]
    else:
        lines += [
            'left = "left.png"', 'right = "right.png"',
            f"fx = {float(K[0, 0])!r}", f"fy = {float(K[1, 1])!r}", f"cx = {float(K[0, 2])!r}", f"cy = {float(K[1, 2])!r}",
            f"baseline_m = {rig.baseline_m!r}",
        ]
    lines += [
        "",
        "[arm]",
        f"reach_m = {spec.reach_m!r}",
        f"T_arm_from_camera = {_matrix_toml(T_arm_from_camera)}",
    ]
    if image_names:
        lines.append(f"T_arm_from_world = {_matrix_toml(T_arm_from_world)}")
    lines += [
        "",
        "[render]   # how it was made (informative)",
        f"seed = {spec.seed}",
        f"rocks = {len(scene.rocks)}",
        f"camera_height_m = {rig.camera_height_m!r}",
        f"arm_shoulder_height_m = {rig.arm_height_m!r}",
        f"sun_direction_world = [{', '.join(f'{float(x):.6f}' for x in scene.sun)}]",
    ]
    for rock in truth_rocks:
        lines += ["", "[[science]]", f"pixel = [{rock['pixel'][0]}, {rock['pixel'][1]}]", f"sv = {rock['sv']}"]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------- scene lists
def read_scene_list(path: str | Path) -> list[SceneSpec]:
    """datasets/scenes.toml: [[scene]] tables with name, seed and optional reach_m, views, rocks, width, height."""
    path = Path(path)
    document = read_document(path, "TOML")
    entries = document.get("scene")
    if not isinstance(entries, list) or not entries:
        raise DatasetError(path, "[[scene]]", "missing: list the scenes as [[scene]] tables")
    specs, names = [], set()
    for index, entry in enumerate(entries):
        where = f"scene[{index}]"
        for key in ("name", "seed"):
            if key not in entry:
                raise DatasetError(path, f"{where}.{key}", "missing key")
        name = entry["name"]
        if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
            raise DatasetError(path, f"{where}.name", f"must be a plain folder name, got {name!r}")
        if name in names:
            raise DatasetError(path, f"{where}.name", f"duplicate scene name {name!r}")
        names.add(name)
        values = {}
        for key, kind in (("seed", int), ("reach_m", float), ("views", int), ("rocks", int), ("width", int),
                          ("height", int)):
            if key in entry:
                value = entry[key]
                if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and not isinstance(value, int)):
                    raise DatasetError(path, f"{where}.{key}", f"must be {'an integer' if kind is int else 'a number'}, got {value!r}")
                values[key] = kind(value)
        spec = SceneSpec(name=name, **values)
        check_spec(spec, path, where)
        specs.append(spec)
    return specs


def check_spec(spec: SceneSpec, path: str | Path = "render-scenes", where: str = "") -> None:
    prefix = f"{where}." if where else ""
    if spec.reach_m <= 0:
        raise DatasetError(path, f"{prefix}reach_m", f"must be positive, got {spec.reach_m}")
    if spec.views == 1 or spec.views < 0 or spec.views > 30:
        raise DatasetError(path, f"{prefix}views", f"must be 0 (stereo) or 2..30, got {spec.views}")
    if spec.rocks is not None and not 1 <= spec.rocks <= 40:
        raise DatasetError(path, f"{prefix}rocks", f"must be 1..40, got {spec.rocks}")
    if not (64 <= spec.width <= 4096 and 48 <= spec.height <= 4096):
        raise DatasetError(path, f"{prefix}width", f"image size {spec.width}x{spec.height} out of 64x48..4096x4096")
