"""Rendered scenes: the truth agrees with the pixels, SGBM agrees with the true disparity, seeds reproduce."""
from __future__ import annotations

import hashlib
from pathlib import Path

import cv2  # before pycolmap
import numpy as np
import pytest

from datasets import DatasetError, discover, load, read_image, read_pfm
from datasets.render import SceneSpec, read_scene_list, render_scene

ROOT = Path(__file__).resolve().parents[1]
RENDERED = ROOT / "datasets" / "rendered"


@pytest.fixture(scope="module")
def stereo_scene(tmp_path_factory) -> Path:
    """A 640x480 rover scene, rendered here so these tests do not depend on `make datasets`."""
    return render_scene(SceneSpec(name="t", seed=7, reach_m=2.3, width=640, height=480),
                        tmp_path_factory.mktemp("render") / "t")


def shipped_scenes() -> list[Path]:
    return discover(RENDERED) if (RENDERED / ".complete").exists() else []


def scenes_to_check(stereo_scene: Path) -> list[Path]:
    return [stereo_scene, *shipped_scenes()]


def camera_pixels(dataset, centroids_arm: np.ndarray) -> np.ndarray:
    T_camera_from_arm = np.linalg.inv(dataset.arm.T_arm_from_camera)
    camera = centroids_arm @ T_camera_from_arm[:3, :3].T + T_camera_from_arm[:3, 3]
    assert (camera[:, 2] > 0).all()
    projected = camera @ dataset.intrinsics.K.T
    return projected[:, :2] / projected[:, 2:3]


def test_scene_folder_has_every_file(stereo_scene):
    names = {p.name for p in stereo_scene.iterdir()}
    assert {"dataset.toml", "left.png", "right.png", "truth.json", "labels.png", "disparity_true.pfm"} <= names
    dataset = load(stereo_scene)
    assert dataset.kind == "stereo" and dataset.image_size == (640, 480)
    labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
    assert labels.dtype == np.uint16 and labels.shape == (480, 640)
    assert read_pfm(dataset.disparity_true).shape == (480, 640)
    assert not list(stereo_scene.parent.glob(".t.*")), "temporary folder left behind"


def test_truth_centroids_project_onto_their_rocks(stereo_scene):
    checked = 0
    for folder in scenes_to_check(stereo_scene):
        dataset = load(folder)
        labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
        pixels = camera_pixels(dataset, np.array([rock.centroid_arm_m for rock in dataset.truth]))
        for rock, (u, v) in zip(dataset.truth, pixels):
            ui, vi = int(round(u)), int(round(v))
            window = labels[max(vi - 3, 0):vi + 4, max(ui - 3, 0):ui + 4]
            assert (window == rock.id).any(), f"{dataset.name} rock {rock.id}: centroid projects to ({u:.1f}, {v:.1f})"
            checked += 1
    assert checked >= 5


def test_truth_rocks_are_plausible_and_varied(stereo_scene):
    for folder in scenes_to_check(stereo_scene):
        dataset = load(folder)
        labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
        truth = dataset.truth
        assert len(truth) >= 5, dataset.name
        for rock in truth:
            assert labels[rock.pixel[1], rock.pixel[0]] == rock.id
            assert rock.visible_pixels == int((labels == rock.id).sum()) > 0
            assert 0.03 <= rock.width_m <= rock.length_m <= 0.62, (dataset.name, rock)
            assert rock.footprint_area_m2 == pytest.approx(rock.length_m * rock.width_m, rel=1e-5)
            assert 0.0 < rock.height_m < rock.length_m
            assert 20 <= rock.sv <= 130
        distances = np.array([np.linalg.norm(rock.centroid_arm_m) for rock in truth])
        reach = dataset.arm.reach_m
        assert (distances <= reach).sum() >= 3 and (distances > reach).sum() >= 1, (dataset.name, distances)
        assert len({rock.sv for rock in truth}) >= 3
        assert np.mean([rock.visible_pixels >= 400 for rock in truth]) >= 0.6


def test_science_pixels_lie_on_their_rocks(stereo_scene):
    for folder in scenes_to_check(stereo_scene):
        dataset = load(folder)
        labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
        by_id = {rock.id: rock for rock in dataset.truth}
        assert len(dataset.science) == len(dataset.truth)
        for entry in dataset.science:
            rock = by_id[int(labels[entry.pixel[1], entry.pixel[0]])]
            assert rock.sv == entry.sv


def test_sgbm_matches_true_disparity_on_the_ground(stereo_scene):
    """Plain OpenCV SGBM (8 paths) on the rendered pair: median error on ground pixels well under 0.5 px.

    The signed median is checked too: a half-pixel convention slip in the renderer would show up there.
    """
    dataset = load(stereo_scene)
    left = read_image(dataset.left, grayscale=True)
    right = read_image(dataset.right, grayscale=True)
    truth = read_pfm(dataset.disparity_true)
    labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
    low = int(np.floor(np.nanmin(truth))) - 4
    count = int(np.ceil((np.nanmax(truth) + 4 - low) / 16) * 16)
    block = 5
    matcher = cv2.StereoSGBM_create(minDisparity=low, numDisparities=count, blockSize=block, P1=8 * block ** 2,
                                    P2=32 * block ** 2, uniquenessRatio=5, disp12MaxDiff=1,
                                    mode=cv2.STEREO_SGBM_MODE_HH)
    disparity = matcher.compute(left, right).astype(np.float32) / 16.0
    ground = (labels == 0) & (disparity > low) & np.isfinite(truth)
    assert ground.mean() > 0.5
    error = disparity[ground] - truth[ground]
    assert np.median(np.abs(error)) < 0.5
    assert abs(np.median(error)) < 0.15
    assert (np.abs(error) > 2).mean() < 0.02


def test_near_rocks_reach_rover_scale_disparities():
    scenes = [load(p) for p in shipped_scenes() if load(p).kind == "stereo"]
    if not scenes:
        pytest.skip("datasets/rendered/ not made yet: `make datasets`")
    largest = max(float(np.nanmax(read_pfm(d.disparity_true))) for d in scenes)
    assert largest >= 250


def test_same_seed_same_files_other_seed_other_files(tmp_path):
    from reports.cli import main

    spec = SceneSpec(name="scene-0005", seed=5, reach_m=1.0, rocks=4, width=320, height=240)
    first = render_scene(spec, tmp_path / "a" / spec.name)
    code = main(["render-scenes", "--out", str(tmp_path / "b"), "--count", "1", "--seed", "5", "--reach-m", "1.0",
                 "--rocks", "4", "--width", "320", "--height", "240"])
    assert code == 0
    second = tmp_path / "b" / spec.name

    def digests(folder: Path) -> dict[str, str]:
        return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(folder.rglob("*")) if p.is_file()}

    assert digests(first) == digests(second)
    other = render_scene(SceneSpec(name="o", seed=6, reach_m=1.0, rocks=4, width=320, height=240), tmp_path / "o")
    assert (first / "left.png").read_bytes() != (other / "left.png").read_bytes()


def test_another_noise_seed_redraws_only_the_sensor_noise(tmp_path):
    """The same scene with another draw of its sensor noise: truth, labels and true disparity unchanged; the
    images differ by the difference of two independent draws (sigma sqrt(2) x SENSOR_NOISE_SIGMA)."""
    from datasets.render import SENSOR_NOISE_SIGMA

    spec = SceneSpec(name="n", seed=5, reach_m=1.0, rocks=4, width=320, height=240)
    shipped = render_scene(spec, tmp_path / "shipped")
    redrawn = render_scene(spec, tmp_path / "redrawn", noise_seed=1)
    for name in ("truth.json", "labels.png", "disparity_true.pfm", "dataset.toml"):
        assert (shipped / name).read_bytes() == (redrawn / name).read_bytes(), name
    for name in ("left.png", "right.png"):
        difference = read_image(shipped / name).astype(float) - read_image(redrawn / name).astype(float)
        unclipped = (read_image(shipped / name) > 8) & (read_image(shipped / name) < 247)
        assert abs(difference[unclipped].std() - np.sqrt(2) * SENSOR_NOISE_SIGMA) < 0.3, difference.std()
        assert abs(difference[unclipped].mean()) < 0.1


def test_multiview_scene_has_consistent_known_poses(tmp_path):
    import pycolmap

    folder = render_scene(SceneSpec(name="mv", seed=11, reach_m=2.3, views=3, rocks=5, width=320, height=240),
                          tmp_path / "mv")
    dataset = load(folder)
    assert dataset.kind == "colmap" and len(dataset.images) == 3
    reconstruction = pycolmap.Reconstruction(str(dataset.model))
    poses = {}
    for image in reconstruction.images.values():
        pose = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
        T = np.eye(4)
        T[:3, :3] = pose.rotation.matrix()
        T[:3, 3] = pose.translation
        poses[image.name] = T
    reference = dataset.reference_image.relative_to(dataset.root).as_posix()
    baseline = dataset.baseline_image.relative_to(dataset.root).as_posix()
    # T_arm_from_camera = T_arm_from_world @ T_world_from_camera of the reference view.
    np.testing.assert_allclose(dataset.arm.T_arm_from_world @ np.linalg.inv(poses[reference]),
                               dataset.arm.T_arm_from_camera, atol=1e-6)
    centre = lambda T: -T[:3, :3].T @ T[:3, 3]  # noqa: E731
    assert np.linalg.norm(centre(poses[reference]) - centre(poses[baseline])) == pytest.approx(dataset.baseline_m,
                                                                                               rel=1e-6)
    # The truth centroids project onto their rocks in the reference view's labels as well.
    labels = cv2.imread(str(dataset.labels), cv2.IMREAD_UNCHANGED)
    for rock, (u, v) in zip(dataset.truth, camera_pixels(dataset, np.array([r.centroid_arm_m for r in dataset.truth]))):
        ui, vi = int(round(u)), int(round(v))
        assert (labels[max(vi - 3, 0):vi + 4, max(ui - 3, 0):ui + 4] == rock.id).any()


def test_scene_list_and_its_errors(tmp_path):
    specs = read_scene_list(ROOT / "datasets" / "scenes.toml")
    assert sum(s.views == 0 for s in specs) >= 4 and sum(s.views >= 2 for s in specs) >= 1
    assert {s.reach_m for s in specs} >= {1.0, 2.3}
    assert len({s.name for s in specs}) == len(specs)
    bad = tmp_path / "scenes.toml"
    for text, field in [
        ('[[scene]]\nseed = 1\n', "scene[0].name"),
        ('[[scene]]\nname = "a"\nseed = 1\nviews = 1\n', "scene[0].views"),
        ('[[scene]]\nname = "a"\nseed = 1\n[[scene]]\nname = "a"\nseed = 2\n', "scene[1].name"),
        ('[[scene]]\nname = "../up"\nseed = 1\n', "scene[0].name"),
        ('title = "none"\n', "[[scene]]"),
    ]:
        bad.write_text(text)
        with pytest.raises(DatasetError) as raised:
            read_scene_list(bad)
        assert raised.value.field == field, str(raised.value)
