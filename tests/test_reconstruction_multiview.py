"""Multi-view reconstruction: templeRing with known poses, SfM on a rendered set, import order, bad input."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import datasets
from pipeline.errors import PipelineError
from pipeline.reconstruction import reconstruct
from pipeline.reconstruction import transform_points
from reports.benchmarks.multiview import _umeyama  # similarity (s, R, t): target ~ s R source + t

ROOT = Path(__file__).resolve().parents[1]
TEMPLE = ROOT / "datasets" / "mview_templeRing_subset"
RENDERED_MULTIVIEW = ROOT / "datasets" / "rendered" / "rover-multiview"


def test_pycolmap_import_does_not_break_png_writing(tmp_path):
    target = tmp_path / "written.png"
    code = ("import numpy as np, pipeline.reconstruction.multiview, pycolmap, cv2\n"
            f"assert cv2.imwrite({str(target)!r}, np.zeros((8, 8, 3), np.uint8))\n"
            f"assert cv2.imread({str(target)!r}).shape == (8, 8, 3)\n")
    completed = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr[-2000:]
    assert target.stat().st_size > 0


@pytest.fixture(scope="module")
def temple():
    ds = datasets.load(TEMPLE)
    return ds, reconstruct(ds)


def _world_cloud(rec):
    return transform_points(rec.T_world_from_camera, rec.cloud_points.astype(np.float64))


def test_temple_fused_cloud_inside_published_bounding_box(temple):
    ds, rec = temple
    points = _world_cloud(rec)
    assert len(points) > 50_000
    low, high = np.asarray(ds.bounding_box_world_m)
    inside = np.all((points >= low) & (points <= high), axis=1)
    assert inside.mean() >= 0.95, f"{100 * inside.mean():.1f} % of the fused points inside the box"
    # and it is not a blob in one corner: it spans most of the box
    extent = np.percentile(points, 99, axis=0) - np.percentile(points, 1, axis=0)
    assert np.all(extent > 0.6 * (high - low))
    # The note (it lands in results.json) names the model by its path inside the dataset, never absolutely.
    assert "poses from the model sparse/0 (" in " ".join(rec.notes) and str(ds.root) not in " ".join(rec.notes)


def test_temple_cloud_reprojects_onto_the_silhouette(temple):
    import pycolmap

    ds, rec = temple
    points = _world_cloud(rec)
    model = pycolmap.Reconstruction(str(ds.model))
    K = ds.intrinsics.K
    for image in model.images.values():
        matrix = np.asarray(image.cam_from_world().matrix())
        camera = points @ matrix[:, :3].T + matrix[:, 3]
        uv = camera[:, :2] / camera[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        gray = datasets.read_image(ds.root / image.name, grayscale=True)
        silhouette = cv2.dilate((gray > 20).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0  # the backdrop is black
        u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        inside = (u >= 0) & (u < gray.shape[1]) & (v >= 0) & (v < gray.shape[0])
        assert inside.mean() > 0.99, image.name
        on_object = silhouette[v[inside], u[inside]].mean()
        assert on_object > 0.93, f"{image.name}: {100 * on_object:.1f} % of the points land on the temple"


def test_temple_reference_view_disparity_and_pixel_mapping(temple):
    ds, rec = temple
    assert rec.disparity.shape == rec.left.shape[:2]
    # The temple (grey > 20 in `left`) has an estimate, the black backdrop none (figures of 2026-12-18: 82 % and
    # 0.08 %; the single reference pair before: 81 % and 0.18 %).
    gray = cv2.cvtColor(rec.left, cv2.COLOR_RGB2GRAY)
    silhouette = gray > 20
    near = cv2.dilate(silhouette.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    finite = np.isfinite(rec.disparity)
    assert finite[silhouette].mean() > 0.75 and finite[~near].mean() < 0.01
    assert rec.left_from_dataset_H is not None and not rec.approximate
    # `left` is the reference view (rectified): its pixels, mapped, show what the reference image shows.
    reference = datasets.read_image(ds.reference_image, grayscale=True).astype(np.float64)
    rectified = cv2.cvtColor(rec.left, cv2.COLOR_RGB2GRAY).astype(np.float64)
    v, u = np.mgrid[40:440:8, 40:600:8]
    uv = rec.to_left_pixels(np.c_[u.ravel(), v.ravel()])
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < rectified.shape[1] - 1) & (uv[:, 1] >= 0) & (uv[:, 1] < rectified.shape[0] - 1)
    assert inside.mean() > 0.99
    sampled = rectified[np.rint(uv[inside, 1]).astype(int), np.rint(uv[inside, 0]).astype(int)]
    assert np.corrcoef(sampled, reference[v.ravel()[inside], u.ravel()[inside]])[0, 1] > 0.9


def _colmap_dataset(tmp_path, images, **fields):
    folder = tmp_path / "views"
    folder.mkdir()
    paths = []
    for number, image in enumerate(images):
        path = folder / f"{number:03d}.png"
        cv2.imwrite(str(path), image)
        paths.append(path)
    (tmp_path / "dataset.toml").write_text("")
    return datasets.Dataset(name="views", kind="colmap", root=tmp_path, intrinsics=None,
                            image_size=(images[0].shape[1], images[0].shape[0]), images=tuple(paths),
                            reference_image=paths[0], **fields)


def test_a_single_view_is_an_error(tmp_path):
    ds = _colmap_dataset(tmp_path, [np.full((60, 80, 3), 100, np.uint8)])
    with pytest.raises(PipelineError, match="at least two"):
        reconstruct(ds)


def test_views_that_do_not_register_are_an_error(tmp_path):
    rng = np.random.default_rng(3)
    noise = [cv2.GaussianBlur(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8), (5, 5), 0) for _ in range(2)]
    ds = _colmap_dataset(tmp_path, noise)
    with pytest.raises(PipelineError, match="fewer than two views|registered"):
        reconstruct(ds)


def test_height_scale_recovers_the_model_scale_from_the_cameras_height_above_level_ground():
    """A model in its own units (metres / 20) of a level ground 1.5 m under a camera pitched 40 deg down, with
    rocks on it: the camera's known height gives back the factor 20; a ground above the camera is refused."""
    from pipeline.reconstruction.multiview import View, height_scale

    rng = np.random.default_rng(1)
    pitch = np.radians(40.0)
    # camera frame (x right, y down, z forward) -> arm frame (x right, y forward, z up), camera at 1.5 m
    R_arm_cam = np.array([[1.0, 0.0, 0.0], [0.0, -np.sin(pitch), np.cos(pitch)], [0.0, -np.cos(pitch), -np.sin(pitch)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_arm_cam, [0.0, 0.0, 1.1]          # ground_z_m = -0.4: 1.5 m below the camera
    ground = np.c_[rng.uniform(-1.5, 1.5, 3000), rng.uniform(0.5, 4.0, 3000), np.full(3000, -0.4)]
    rocks = np.c_[rng.uniform(-1.5, 1.5, 400), rng.uniform(0.5, 4.0, 400), rng.uniform(-0.35, -0.2, 400)]
    arm_points = np.concatenate([ground, rocks])
    # the model's world: the arm frame turned about z by 30 deg, shifted and shrunk 20 times
    turn = np.array([[np.cos(0.5), -np.sin(0.5), 0.0], [np.sin(0.5), np.cos(0.5), 0.0], [0.0, 0.0, 1.0]])
    world = (arm_points @ turn.T + [3.0, -2.0, 0.5]) / 20.0
    centre_world = (T[:3, 3] @ turn.T + [3.0, -2.0, 0.5]) / 20.0
    R_cam_world = R_arm_cam.T @ turn.T                        # world -> camera rotation
    view = View("ref.png", np.zeros((2, 2, 3), np.uint8), np.eye(3), R_cam_world, -R_cam_world @ centre_world)
    scale, band = height_scale(world, view, T, -0.4)
    assert scale == pytest.approx(20.0, rel=1e-3)
    assert band >= 2500                                       # the ground's points, not the rocks'
    with pytest.raises(PipelineError, match="above the camera"):
        height_scale(world, view, T, 1.2)


def test_the_sfm_scale_comes_from_the_baseline_else_the_cameras_height_and_says_which(tmp_path):
    """Two views 0.3 model units apart over a level ground 1.5 m below the reference camera, in a model shrunk
    20 times: a 6 m baseline gives 20 and the height checks it; the height alone gives 20; neither gives 1."""
    import dataclasses

    from pipeline.reconstruction.multiview import View, _sfm_scale

    rng = np.random.default_rng(2)
    T = np.eye(4)
    T[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]   # looking along the arm's +y, level
    T[:3, 3] = [0.0, 0.0, 1.1]                                         # 1.5 m above a ground at z = -0.4
    ground = np.c_[rng.uniform(-1, 1, 500), rng.uniform(1, 3, 500), np.full(500, -0.4)] / 20.0   # world = arm / 20
    R = T[:3, :3].T
    views = [View(name, np.zeros((2, 2, 3), np.uint8), np.eye(3), R, -R @ (T[:3, 3] + [dx, 0.0, 0.0]) / 20.0)
             for name, dx in (("a.png", 0.0), ("b.png", 6.0))]
    base = _colmap_dataset(tmp_path, [np.zeros((40, 60, 3), np.uint8)] * 2, baseline_m=6.0,
                           arm=datasets.ArmConfig(reach_m=2.3, T_arm_from_camera=T, ground_z_m=-0.4))
    notes = []
    scale, how = _sfm_scale(base, views, ground, "a.png", "b.png", notes)
    assert scale == pytest.approx(20.0) and "baseline" in how
    assert len(notes) == 1 and "scale check" in notes[0] and "0.00 % from the baseline" in notes[0]
    notes = []
    scale, how = _sfm_scale(dataclasses.replace(base, baseline_m=None), views, ground, "a.png", None, notes)
    assert scale == pytest.approx(20.0, rel=1e-6) and "height above the ground" in how and notes == []
    notes = []
    no_ground = dataclasses.replace(base, baseline_m=None, arm=dataclasses.replace(base.arm, ground_z_m=None))
    scale, how = _sfm_scale(no_ground, views, ground, "a.png", None, notes)
    assert scale == 1.0 and "no metric scale" in notes[0]


@pytest.mark.slow
def test_sfm_without_the_model_recovers_the_rendered_cameras(tmp_path):
    import tempfile

    import pycolmap

    from pipeline.reconstruction.multiview import (_relative_name, _views_from_reconstruction, height_scale,
                                                   metric_scale, structure_from_motion)

    if not (RENDERED_MULTIVIEW / "dataset.toml").is_file():
        pytest.skip("datasets/rendered/rover-multiview is absent: run `make datasets`")
    ds = datasets.load(RENDERED_MULTIVIEW)
    images = {_relative_name(p, ds.root): datasets.read_image(p) for p in ds.images}
    with tempfile.TemporaryDirectory() as workdir:
        model = structure_from_motion(Path(ds.images[0]).parent, sorted(Path(n).name for n in images), ds,
                                      Path(workdir), lambda message: None)
        found = _views_from_reconstruction(model, images, ds)
        sparse = np.array([point.xyz for point in model.points3D.values()])
    truth = {view.name: view.centre for view in
             _views_from_reconstruction(pycolmap.Reconstruction(str(ds.model)), images, ds)}
    assert len(found) == len(truth)
    recovered = np.array([view.centre for view in found])
    true = np.array([truth[view.name] for view in found])
    s, R, t = _umeyama(recovered, true)
    error = np.linalg.norm(s * recovered @ R.T + t - true, axis=1)
    scene_size = float(np.linalg.norm(true.max(0) - true.min(0)))
    assert error.max() <= 0.01 * scene_size, f"camera centre error {error.max():.5f} m, scene {scene_size:.3f} m"
    # the known baseline gives the same metric scale as the alignment to the truth
    scale = metric_scale(found, _relative_name(ds.reference_image, ds.root),
                         _relative_name(ds.baseline_image, ds.root), ds.baseline_m)
    assert scale == pytest.approx(s, rel=0.01)
    # so does the reference camera's height above the ground (its world z is 0: the arm frame's -0.8 m),
    # within the rendered ground's own tilt and undulation (-1.0 % measured)
    reference = next(view for view in found if view.name == _relative_name(ds.reference_image, ds.root))
    by_height, _ = height_scale(sparse, reference, ds.arm.T_arm_from_camera, -0.8)
    assert by_height == pytest.approx(s, rel=0.02)


@pytest.mark.slow
def test_rendered_multiview_dense_cloud_matches_the_truth():
    if not (RENDERED_MULTIVIEW / "dataset.toml").is_file():
        pytest.skip("datasets/rendered/rover-multiview is absent: run `make datasets`")
    ds = datasets.load(RENDERED_MULTIVIEW)
    rec = reconstruct(ds)
    points_arm = rec.points_arm()
    for rock in ds.truth:
        u, v = np.rint(rec.to_left_pixels(np.array([rock.pixel]))[0]).astype(int)
        point = points_arm[v, u]
        if np.isfinite(point).all():
            # a pixel on the rock's surface lies within the rock's size of its centroid
            assert np.linalg.norm(point - rock.centroid_arm_m) < max(rock.length_m, 0.1)


@pytest.mark.slow
def test_rendered_multiview_without_the_model_lands_in_the_arm_frame():
    import dataclasses

    if not (RENDERED_MULTIVIEW / "dataset.toml").is_file():
        pytest.skip("datasets/rendered/rover-multiview is absent: run `make datasets`")
    ds = dataclasses.replace(datasets.load(RENDERED_MULTIVIEW), model=None)
    rec = reconstruct(ds)
    assert any("structure from motion" in note for note in rec.notes)
    points_arm = rec.points_arm()
    checked = 0
    for rock in ds.truth:
        u, v = np.rint(rec.to_left_pixels(np.array([rock.pixel]))[0]).astype(int)
        point = points_arm[v, u]
        if np.isfinite(point).all():
            assert np.linalg.norm(point - rock.centroid_arm_m) < max(rock.length_m, 0.1)
            checked += 1
    assert checked >= len(ds.truth) // 2


@pytest.mark.slow
def test_structure_from_motion_gives_byte_identical_results(tmp_path):
    """The same images twice through SfM and the whole run: the same results.json, byte for byte (pycolmap is
    seeded and runs on one thread; two unseeded runs of a 13-view set had found other rocks)."""
    import shutil

    if not (RENDERED_MULTIVIEW / "dataset.toml").is_file():
        pytest.skip("datasets/rendered/rover-multiview is absent: run `make datasets`")
    copy = tmp_path / "rover-multiview-sfm"
    shutil.copytree(RENDERED_MULTIVIEW, copy, ignore=shutil.ignore_patterns("sparse"))
    toml = (copy / "dataset.toml").read_text()
    (copy / "dataset.toml").write_text("\n".join(line for line in toml.splitlines() if not line.startswith("model")))
    outputs = []
    for run in ("first", "second"):
        completed = subprocess.run([sys.executable, "-m", "reports", "run", str(copy), "--out", str(tmp_path / run),
                                    "--no-progress"], cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert completed.returncode == 0, completed.stderr[-2000:]
        written = sorted((tmp_path / run).glob("*/results.json"))  # DIR/<dataset name>/results.json
        assert len(written) == 1
        outputs.append(written[0].read_bytes())
    assert b"structure from motion" in outputs[0]
    assert outputs[0] == outputs[1]
