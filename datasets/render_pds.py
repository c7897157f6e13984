"""Rendered PDS pairs with truth: a rendered scene rendered again through CAHVOR or CAHVORE models and
written as PDS3 products with their labels (a kind "pds" dataset whose answer is known).

`pds_pair_from_rendered(source, out, kind)` takes a rendered stereo scene (datasets/render.py: rectified
pinhole pair, truth in the arm frame) and
- puts it in a rover frame (x forward, y right, z down) with the arm's shoulder at SHOULDER_ROVER_M;
- gives each camera a lens model: the pinhole's CAHV, an optical axis O tilted off A, radial terms R (and for
  CAHVORE a linearity L and entrance-pupil terms E), and turns the right camera a little (toe-in, roll,
  pitch) so that rectification has real work to do;
- renders each raw image again from the scene's seed (datasets.scene.build_scene, datasets.render.Renderer:
  the same rocks, ground, textures and sun), casting each raw pixel's own rays over its area
  (camera_models.unproject, CAHVORE's moving entrance pupil included; PIXEL_SAMPLES): no resampling; 12-bit
  values in 16-bit MSB words like the flight products, grey (the rover's Navcams and Hazcams are single band);
- maps the truth's and the science entries' pixels into the raw left image, keeps truth.json's arm-frame
  centroids, and writes dataset.toml with [arm] T_arm_from_rover (exact).
`seen_by(source, model, width, height)` gives what any CAHV camera in that rover frame sees (depth, labels):
the truth a rectified pair's disparity is checked against.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import cv2
import numpy as np

from datasets.camera_models import CameraModel, project, unproject
from datasets.load import load
from datasets.pds import write_product
from datasets.render import Renderer
from datasets.scene import SceneSpec, build_scene

SHOULDER_ROVER_M = (1.0, 0.3, -0.8)
R_ROVER_FROM_ARM = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
LENSES = {
    "CAHVOR": {"R": (0.0, 0.04, 0.01), "E": None, "linearity": 1.0},
    "CAHVORE": {"R": (0.0, 0.03, 0.005), "E": (0.001, 0.0005, 0.0), "linearity": 0.9},
}
RIGHT_TURN_DEG = (0.8, 0.3, 0.2)
"""The right camera's extra yaw (toe-in), roll and pitch, degrees."""
PIXEL_SAMPLES = 2
"""Rays per raw pixel along each axis (a grid over the pixel's area, averaged in linear light): a sensor pixel
integrates over its area. One ray at the centre aliases the texture's finest cells, and the rectification's
resampling then turns that aliasing into matching errors (docs/notes/stereo.md, decision 13)."""


def _rotation(axis: np.ndarray, degrees: float) -> np.ndarray:
    rotation, _ = cv2.Rodrigues(np.asarray(axis, float) / np.linalg.norm(axis) * np.radians(degrees))
    return rotation


def right_turned(R_left: np.ndarray) -> np.ndarray:
    """The right camera's rotation (3, 3; rover from camera; x right, y down, z along the axis) turned by
    RIGHT_TURN_DEG from the left's: toe-in, the axis turned toward the left camera (-x), so the two axes meet
    in front of the pair; then roll about the axis and pitch about x.

    Until 2026-12-25 the yaw turned the axis toward +x, away from the left camera (a toe-out), so the band of
    the left image the right camera cannot see was wider than the rig meant (docs/notes/stereo-pds.md)."""
    yaw, roll, pitch = RIGHT_TURN_DEG
    return R_left @ _rotation([0, 1, 0], -yaw) @ _rotation([0, 0, 1], roll) @ _rotation([1, 0, 0], pitch)


def _cahv(C: np.ndarray, R_rover_from_camera: np.ndarray, K: np.ndarray) -> CameraModel:
    x, y, z = R_rover_from_camera.T
    return CameraModel("CAHV", C=C, A=z, H=K[0, 0] * x + K[0, 2] * z, V=K[1, 1] * y + K[1, 2] * z,
                       frame="ROVER_NAV_FRAME")


def _lens(cahv: CameraModel, kind: str) -> CameraModel:
    lens = LENSES[kind]
    x = (cahv.H - (cahv.H @ cahv.A) * cahv.A)
    O = _rotation(x, 0.3) @ cahv.A
    return CameraModel(kind, C=cahv.C, A=cahv.A, H=cahv.H, V=cahv.V, O=O, R=np.array(lens["R"]),
                       E=None if lens["E"] is None else np.array(lens["E"]), linearity=lens["linearity"],
                       frame=cahv.frame)


class _ModelCamera:
    """What datasets.render.Renderer needs of a camera (width, height, rays()), through a CAHV(OR(E)) model."""

    def __init__(self, model: CameraModel, T_world_from_rover: np.ndarray, width: int, height: int,
                 offset: tuple[float, float] = (0.0, 0.0)):
        self.model, self.T, self.width, self.height = model, T_world_from_rover, width, height
        self.offset = offset

    def rays(self) -> np.ndarray:
        """(H, W, 6) float32: each pixel's ray (through the pixel's centre + `offset`, px) origin and unit
        direction in the scene's world frame."""
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64) + self.offset[0],
                           np.arange(self.height, dtype=np.float64) + self.offset[1])
        origins, directions = unproject(self.model, np.stack([u.ravel(), v.ravel()], axis=1))
        R, t = self.T[:3, :3], self.T[:3, 3]
        rays = np.concatenate([origins @ R.T + t, directions @ R.T], axis=1)
        return rays.reshape(self.height, self.width, 6).astype(np.float32)


def _raw_image(renderer, camera: _ModelCamera, rng: np.random.Generator, samples: int = 1) -> np.ndarray:
    """(H, W) int16 raw product: `samples` x `samples` rays per pixel averaged in linear light (1: the centre
    ray alone), then the renderer's own sensor noise (per RGB channel) and grey, in 12-bit steps."""
    if samples == 1:
        image, _, _ = renderer.render(camera, rng)
    else:
        sigma, renderer.noise_sigma = renderer.noise_sigma, 0.0
        steps = (np.arange(samples) + 0.5) / samples - 0.5
        linear = 0.0
        for dv in steps:
            for du in steps:
                sub = _ModelCamera(camera.model, camera.T, camera.width, camera.height, (du, dv))
                image, _, _ = renderer.render(sub, np.random.default_rng(0))   # sigma 0: no noise
                linear = linear + (image / 255.0) ** 2.2
        renderer.noise_sigma = sigma
        image = 255.0 * (linear / samples ** 2) ** (1 / 2.2) + rng.normal(0.0, sigma, size=linear.shape)
        image = np.clip(np.round(image), 0, 255).astype(np.uint8)
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.int32)
    return (grey * 16).astype(np.int16)   # 8-bit render in the products' 12-bit range


def _label(model: CameraModel, side: str, name: str) -> dict:
    ids = list(model.kind) + (["T", "P"] if model.kind == "CAHVORE" else [])
    components = [tuple(float(c) for c in getattr(model, n)) for n in model.kind]
    if model.kind == "CAHVORE":
        components += [3.0, float(model.linearity)]
    group = {"MODEL_TYPE": model.kind, "MODEL_COMPONENT_ID": tuple(ids)}
    group.update({f"MODEL_COMPONENT_{i}": c for i, c in enumerate(components, start=1)})
    group.update(REFERENCE_COORD_SYSTEM_NAME="ROVER_NAV_FRAME", REFERENCE_COORD_SYSTEM_INDEX=(1, 0))
    return {"INSTRUMENT_HOST_ID": "MSL", "INSTRUMENT_HOST_NAME": "RENDERED (touchability datasets/render_pds.py)",
            "INSTRUMENT_ID": f"NAV_{side}_RENDERED", "FRAME_ID": side, "PLANET_DAY_NUMBER": 0,
            "PRODUCT_ID": name, "GEOMETRIC_CAMERA_MODEL": group}


def _scene_of(dataset):
    """The scene `dataset` was rendered from, drawn again from its seed; checked against the dataset's own pose."""
    truth = json.loads(Path(dataset.truth_file).read_text())
    render = dataset.extra.get("render", {})
    spec = SceneSpec(name=dataset.name, seed=int(truth["seed"]), reach_m=float(truth["reach_m"]),
                     rocks=render.get("rocks"), width=dataset.image_size[0], height=dataset.image_size[1])
    scene = build_scene(spec)
    T_arm_from_camera = scene.T_arm_from_world @ scene.cameras[0].T_world_from_camera
    if not np.allclose(T_arm_from_camera, dataset.arm.T_arm_from_camera, atol=1e-6):
        raise ValueError(f"{dataset.root}: the scene drawn from seed {spec.seed} does not match its dataset.toml")
    return scene


def _rover_from_arm() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_ROVER_FROM_ARM, SHOULDER_ROVER_M
    return T


def seen_by(source: str | Path, model: CameraModel, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """What a CAHV camera `model` in the rover frame of the products made from `source` (e.g. a rectified
    camera of such a pair) sees of the scene: (height, width) float64 depth along the model's axis A (m; inf where
    nothing is hit) and uint16 labels (0 ground, else the rock's id). The truth a rectified pair's disparity
    is checked against (f b / depth)."""
    scene = _scene_of(load(source))
    T_world_from_rover = np.linalg.inv(scene.T_arm_from_world) @ np.linalg.inv(_rover_from_arm())
    renderer = Renderer(scene, np.random.default_rng(0))   # textures and noise do not matter here
    _, hit, labels = renderer.render(_ModelCamera(model, T_world_from_rover, width, height), np.random.default_rng(0))
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    _, rays = unproject(model, np.stack([u.ravel(), v.ravel()], axis=1))
    return hit.astype(np.float64) * (rays @ model.A).reshape(height, width), labels


def _matrix(T: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.9g}" for v in T.ravel()) + "]"


def pds_pair_from_rendered(source: str | Path, out: str | Path,
                           kind: Literal["CAHVOR", "CAHVORE"] = "CAHVOR", *, noise: bool = True,
                           pixel_samples: int = PIXEL_SAMPLES, noise_seed: int | None = None) -> Path:
    """Write `out`/ (dataset.toml, left.IMG, right.IMG, truth.json) from the rendered stereo scene `source`.

    noise: False draws the same raw pixels without sensor noise (an experiment's control: what the noise,
    resampled once by the rectification, does to the figures). pixel_samples: rays per pixel along each axis
    (`PIXEL_SAMPLES`; 1: one ray at each pixel's centre, as before 2026-12-18). noise_seed: another draw of
    the sensor noise (None: the products' own), to see how much a figure owes to one draw.
    """
    dataset = load(source)
    if dataset.kind != "stereo" or not dataset.rectified or dataset.arm is None or dataset.intrinsics is None:
        raise ValueError(f"{source}: needs a rendered rectified stereo scene with an [arm] section")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    K = dataset.intrinsics.K
    T_rover_from_arm = _rover_from_arm()
    T_rover_from_left = T_rover_from_arm @ dataset.arm.T_arm_from_camera
    R_left, C_left = T_rover_from_left[:3, :3], T_rover_from_left[:3, 3]
    C_right = C_left + dataset.baseline_m * R_left[:, 0]
    pinholes = {"LEFT": _cahv(C_left, R_left, K), "RIGHT": _cahv(C_right, R_left, K)}
    R_right = right_turned(R_left)
    models = {"LEFT": _lens(pinholes["LEFT"], kind), "RIGHT": _lens(_cahv(C_right, R_right, K), kind)}
    scene = _scene_of(dataset)
    T_world_from_rover = np.linalg.inv(scene.T_arm_from_world) @ np.linalg.inv(T_rover_from_arm)
    renderer = Renderer(scene, np.random.default_rng([scene.spec.seed, 1]))   # the shipped render's textures
    if not noise:
        renderer.noise_sigma = 0.0
    noise_rng = np.random.default_rng([scene.spec.seed, 4] + ([] if noise_seed is None else [int(noise_seed)]))
    width, height = dataset.image_size
    for side in ("LEFT", "RIGHT"):
        camera = _ModelCamera(models[side], T_world_from_rover, width, height)
        write_product(out / f"{side.lower()}.IMG", _raw_image(renderer, camera, noise_rng, pixel_samples),
                      _label(models[side], side, f"{dataset.name}-{kind}-{side}".upper()))

    def to_raw(pixels: list) -> list[list[float]]:
        origins, rays = unproject(pinholes["LEFT"], np.asarray(pixels, dtype=np.float64).reshape(-1, 2))
        return np.round(project(models["LEFT"], origins + 2.0 * rays), 2).tolist()

    truth = json.loads(Path(dataset.truth_file).read_text())
    for rock in truth["rocks"]:
        rock["pixel"] = [int(round(c)) for c in to_raw([rock["pixel"]])[0]]
    (out / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    science = "".join(f"\n[[science]]\npixel = [{int(round(u))}, {int(round(v))}]\nsv = {entry.sv:g}\n"
                      for entry, (u, v) in zip(dataset.science, to_raw([e.pixel for e in dataset.science])))
    T_arm_from_rover = np.linalg.inv(T_rover_from_arm)
    (out / "dataset.toml").write_text(
        f"# Rendered through {kind} models by datasets/render_pds.py from {dataset.name}; truth: truth.json.\n"
        f'name = "{out.name}"\nkind = "pds"\n\n[camera]\nleft = "left.IMG"\nright = "right.IMG"\n\n'
        f"[arm]\nreach_m = {dataset.arm.reach_m:g}\nT_arm_from_rover = {_matrix(T_arm_from_rover)}\n{science}")
    return out
