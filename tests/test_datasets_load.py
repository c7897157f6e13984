"""The dataset format: every shipped dataset loads, and every malformed input names its file and field."""
from __future__ import annotations

import json
import math
from pathlib import Path

import cv2  # before pycolmap (importing pycolmap first has broken cv2.imwrite)
import numpy as np
import pytest

import datasets
from datasets import DatasetError, discover, load, read_image, read_pfm, write_pfm

ROOT = Path(__file__).resolve().parents[1]
DATASETS = ROOT / "datasets"
REAL = [
    "middlebury2014_Q/Adirondack", "middlebury2014_Q/ArtL", "middlebury2014_Q/Motorcycle", "middlebury2014_Q/Teddy",
    "opencv_chessboard_stereo", "mview_templeRing_subset", "mars_msl_navcam_sol1431", "karlsruhe2010_stereo",
]


def test_discover_finds_every_real_dataset_and_each_loads():
    found = discover(DATASETS)
    assert found == sorted(found)
    relative = {p.relative_to(DATASETS).as_posix() for p in found}
    assert set(REAL) <= relative
    for folder in found:
        dataset = load(folder)
        assert dataset.root == folder.resolve()
        width, height = dataset.image_size
        assert width > 0 and height > 0
        assert dataset.kind in ("stereo", "colmap")
        if dataset.kind == "stereo":
            assert dataset.left.is_file() and dataset.right.is_file()
            assert dataset.baseline_m > 0
        else:
            assert len(dataset.images) >= 2 and dataset.reference_image in dataset.images


def test_rendered_scenes_are_shipped_by_make_datasets():
    rendered = DATASETS / "rendered"
    if not (rendered / ".complete").exists():
        pytest.skip("datasets/rendered/ not made yet: `make datasets` (make test does it first)")
    found = discover(rendered)
    kinds = [load(p).kind for p in found]
    assert kinds.count("stereo") >= 4 and kinds.count("colmap") >= 1
    reaches = {load(p).arm.reach_m for p in found}
    assert {1.0, 2.3} <= reaches


def test_shipped_real_data_fits_the_size_budget():
    total = sum(f.stat().st_size for name in {r.split("/")[0] for r in REAL} for f in (DATASETS / name).rglob("*")
                if f.is_file())
    assert total < 60e6
    for name in {r.split("/")[0] for r in REAL}:
        assert (DATASETS / name / "README.txt").is_file(), f"{name} lacks its README (source, licence)"


def test_middlebury_fields_follow_calib_txt():
    dataset = load(DATASETS / "middlebury2014_Q" / "Adirondack")
    assert dataset.intrinsics.fx == pytest.approx(1038.018)
    assert (dataset.intrinsics.cx, dataset.intrinsics.cy) == pytest.approx((322.037, 243.393))
    assert dataset.baseline_m == pytest.approx(0.176252)
    assert dataset.doffs == pytest.approx(53.271)
    assert dataset.num_disparities == 80 and dataset.num_disparities % 16 == 0
    assert dataset.arm is None


def test_middlebury_pfm_reads_top_row_first():
    """Unknown disparities (+inf) must fall where mask0nocc.png says 'invalid': that fixes the row order."""
    dataset = load(DATASETS / "middlebury2014_Q" / "ArtL")
    disparity = read_pfm(dataset.disparity_true)
    mask = cv2.imread(str(dataset.mask_nonoccluded), cv2.IMREAD_GRAYSCALE)
    assert disparity.shape == mask.shape == (dataset.image_size[1], dataset.image_size[0])
    unknown = ~np.isfinite(disparity)
    assert unknown.any()
    assert (mask[unknown] == 0).mean() > 0.9
    assert (unknown[np.flipud(mask) == 0].mean()) < (unknown[mask == 0].mean())
    known = np.isfinite(disparity) & (mask == 255)
    assert 16 <= np.median(disparity[known]) <= 58  # calib.txt vmin..vmax


def test_pfm_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    gray = rng.normal(size=(5, 7)).astype(np.float32)
    gray[0, 0] = np.inf
    colour = rng.normal(size=(4, 3, 3)).astype(np.float32)
    write_pfm(tmp_path / "g.pfm", gray)
    write_pfm(tmp_path / "c.pfm", colour)
    np.testing.assert_array_equal(read_pfm(tmp_path / "g.pfm"), gray)
    np.testing.assert_array_equal(read_pfm(tmp_path / "c.pfm"), colour)
    assert not list(tmp_path.glob(".*tmp"))
    (tmp_path / "bad.pfm").write_bytes(b"P6\n3 3\n255\n" + bytes(27))
    with pytest.raises(DatasetError, match="not a PFM"):
        read_pfm(tmp_path / "bad.pfm")
    (tmp_path / "short.pfm").write_bytes(b"Pf\n4 4\n-1.0\n" + bytes(20))
    with pytest.raises(DatasetError, match="truncated"):
        read_pfm(tmp_path / "short.pfm")


def test_templering_model_has_the_known_poses():
    import pycolmap

    from datasets.colmap_text import read_middlebury_par

    dataset = load(DATASETS / "mview_templeRing_subset")
    assert dataset.kind == "colmap" and len(dataset.images) == 19
    assert dataset.bounding_box_world_m.shape == (2, 3)
    reconstruction = pycolmap.Reconstruction(str(dataset.model))
    par = read_middlebury_par(dataset.root / "templeR_par.txt")
    centres = {}
    for image in reconstruction.images.values():
        K, R, t = par[image.name]
        pose = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
        np.testing.assert_allclose(pose.rotation.matrix(), R, atol=1e-6)
        np.testing.assert_allclose(pose.translation, t, atol=1e-9)
        centres[image.name] = -R.T @ t
        # The temple (its bounding box's centre) is in front of every camera and inside its image.
        centre = K @ (R @ dataset.bounding_box_world_m.mean(axis=0) + t)
        u, v = centre[:2] / centre[2]
        assert centre[2] > 0 and 0 <= u < 640 and 0 <= v < 480
    camera = next(iter(reconstruction.cameras.values()))
    assert (camera.width, camera.height) == dataset.image_size
    assert camera.params[2] == pytest.approx(dataset.intrinsics.cx + 0.5)  # COLMAP's pixel convention
    gap = np.linalg.norm(centres[dataset.reference_image.name] - centres[dataset.baseline_image.name])
    assert gap == pytest.approx(dataset.baseline_m)


def test_read_image_gives_rgb_or_gray(tmp_path):
    image = np.zeros((6, 8, 3), dtype=np.uint8)
    image[..., 2] = 200  # red in RGB = the last channel of OpenCV's BGR
    cv2.imwrite(str(tmp_path / "a.png"), image)
    rgb = read_image(tmp_path / "a.png")
    assert rgb.shape == (6, 8, 3) and rgb.dtype == np.uint8 and rgb[0, 0, 0] == 200
    assert read_image(tmp_path / "a.png", grayscale=True).shape == (6, 8)
    deep = np.full((4, 4), 65535, dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "deep.png"), deep)
    assert read_image(tmp_path / "deep.png", grayscale=True).max() == 255


# ------------------------------------------------------------------------------------------- malformed
GOOD = """\
name = "tiny"
kind = "stereo"

[camera]
left = "left.png"
right = "right.png"
fx = 100.0
fy = 100.0
cx = 15.5
cy = 11.5
baseline_m = 0.3

[arm]
reach_m = 2.3
T_arm_from_camera = [1,0,0,0, 0,0,1,0, 0,-1,0,1.2, 0,0,0,1]

[[science]]
pixel = [10, 5]
sv = 105
"""


def make_stereo(folder: Path, toml: str = GOOD, right_size=(32, 32)) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    cv2.imwrite(str(folder / "left.png"), rng.integers(0, 255, (32, 32, 3), dtype=np.uint8))
    cv2.imwrite(str(folder / "right.png"), rng.integers(0, 255, (right_size[1], right_size[0], 3), dtype=np.uint8))
    (folder / "dataset.toml").write_text(toml)
    return folder


def test_the_good_tiny_dataset_loads(tmp_path):
    dataset = load(make_stereo(tmp_path / "d"))
    assert dataset.name == "tiny" and dataset.image_size == (32, 32)
    assert dataset.intrinsics.K[0, 2] == 15.5
    assert dataset.arm.reach_m == 2.3 and dataset.arm.T_arm_from_camera.shape == (4, 4)
    assert dataset.science == (datasets.ScienceEntry(pixel=(10, 5), sv=105.0),)
    assert dataset.truth is None and dataset.labels is None
    assert load(tmp_path / "d" / "dataset.toml").root == dataset.root
    before = dataset.fingerprint()
    cv2.imwrite(str(tmp_path / "d" / "left.png"), np.zeros((32, 32, 3), np.uint8))
    assert load(tmp_path / "d").fingerprint() != before


MALFORMED = {
    # id: (how to break GOOD, field named, words in the message)
    "missing image": (lambda t: t.replace('left = "left.png"', 'left = "nope.png"'), "camera.left", "not found"),
    "missing section": (lambda t: t.split("[camera]")[0] + "[arm]" + t.split("[arm]")[1], "[camera]", "missing section"),
    "missing key": (lambda t: t.replace("fx = 100.0\n", ""), "camera.fx", "missing key"),
    "non-numeric": (lambda t: t.replace("fx = 100.0", 'fx = "a hundred"'), "camera.fx", "must be a number"),
    "non-numeric baseline": (lambda t: t.replace("baseline_m = 0.3", 'baseline_m = "30 cm"'), "camera.baseline_m", "number"),
    "negative baseline": (lambda t: t.replace("baseline_m = 0.3", "baseline_m = -0.3"), "camera.baseline_m", "positive"),
    "transform of 15": (lambda t: t.replace("0,0,0,1]", "0,0,1]"), "arm.T_arm_from_camera", "16 numbers"),
    "transform not numbers": (lambda t: t.replace("0,0,0,1]", '0,0,0,"one"]'), "arm.T_arm_from_camera", "finite numbers"),
    "transform scaled": (lambda t: t.replace("[1,0,0,0,", "[2,0,0,0,"), "arm.T_arm_from_camera", "not a rigid"),
    "transform reflected": (lambda t: t.replace("[1,0,0,0,", "[-1,0,0,0,").replace("0,-1,0,1.2", "0,-1,0,1.2"),
                            "arm.T_arm_from_camera", "reflection"),
    "transform bottom row": (lambda t: t.replace("0,0,0,1]", "0,0,1,1]"), "arm.T_arm_from_camera", "last row"),
    "missing reach": (lambda t: t.replace("reach_m = 2.3\n", ""), "arm.reach_m", "missing key"),
    "sv nan": (lambda t: t.replace("sv = 105", "sv = nan"), "science[0].sv", "NaN"),
    "sv too big": (lambda t: t.replace("sv = 105", "sv = 10000"), "science[0].sv", "0..9999"),
    "sv negative": (lambda t: t.replace("sv = 105", "sv = -1"), "science[0].sv", "0..9999"),
    "sv text": (lambda t: t.replace("sv = 105", 'sv = "high"'), "science[0].sv", "number"),
    "pixel outside": (lambda t: t.replace("pixel = [10, 5]", "pixel = [32, 5]"), "science[0].pixel", "outside"),
    "pixel negative": (lambda t: t.replace("pixel = [10, 5]", "pixel = [3, -1]"), "science[0].pixel", "outside"),
    "pixel not a pair": (lambda t: t.replace("pixel = [10, 5]", "pixel = [10]"), "science[0].pixel", "[u, v]"),
    "unknown kind": (lambda t: t.replace('kind = "stereo"', 'kind = "lidar"'), "kind", "unknown kind"),
    "missing kind": (lambda t: t.replace('kind = "stereo"\n', ""), "kind", "missing key"),
    "odd disparity count": (lambda t: t + "\n[stereo]\nnum_disparities = 100\n", "stereo.num_disparities", "multiple of 16"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_dataset_names_file_and_field(tmp_path, case):
    breaker, field, words = MALFORMED[case]
    folder = make_stereo(tmp_path / "d", breaker(GOOD))
    with pytest.raises(DatasetError) as raised:
        load(folder)
    error = raised.value
    assert error.field == field, str(error)
    assert words in error.message, str(error)
    assert str(error).startswith(str(error.path)) and field in str(error)
    named = error.path.name
    assert named in ("dataset.toml", "nope.png"), str(error)


def test_unreadable_image_is_named(tmp_path):
    folder = make_stereo(tmp_path / "d")
    (folder / "right.png").write_bytes(b"this is not a png")
    with pytest.raises(DatasetError) as raised:
        load(folder)
    assert raised.value.field == "camera.right" and raised.value.path.name == "right.png"
    assert "decoded" in raised.value.message


def test_pair_of_different_sizes_is_refused(tmp_path):
    folder = make_stereo(tmp_path / "d", right_size=(40, 32))
    with pytest.raises(DatasetError, match="differs from the left") as raised:
        load(folder)
    assert raised.value.field == "camera.right"


def test_invalid_toml_and_missing_toml(tmp_path):
    folder = make_stereo(tmp_path / "d", GOOD.replace("fx = 100.0", "fx = = 1"))
    with pytest.raises(DatasetError, match="not valid TOML") as raised:
        load(folder)
    assert raised.value.path.name == "dataset.toml"
    with pytest.raises(DatasetError, match="no dataset.toml"):
        load(tmp_path / "empty")


def test_malformed_truth_json_is_named(tmp_path):
    folder = make_stereo(tmp_path / "d")
    rock = {"id": 1, "pixel": [3, 4], "centroid_arm_m": [0.1, 1.0, -0.5], "length_m": 0.2, "width_m": 0.1,
            "height_m": 0.05, "footprint_area_m2": 0.02, "sv": 50}
    (folder / "truth.json").write_text(json.dumps({"rocks": [rock]}))
    assert load(folder).truth[0].centroid_arm_m.tolist() == [0.1, 1.0, -0.5]
    broken = dict(rock)
    del broken["length_m"]
    (folder / "truth.json").write_text(json.dumps({"rocks": [rock, broken]}))
    with pytest.raises(DatasetError) as raised:
        load(folder)
    assert raised.value.path.name == "truth.json" and raised.value.field == "rocks[1].length_m"
    (folder / "truth.json").write_text(json.dumps({"rocks": [dict(rock, centroid_arm_m=[1, 2])]}))
    with pytest.raises(DatasetError, match="3 numbers"):
        load(folder)
    (folder / "truth.json").write_text(json.dumps({"rocks": [dict(rock, sv=math.inf)]}).replace("Infinity", "1e999"))
    with pytest.raises(DatasetError, match="finite"):
        load(folder)


COLMAP = """\
name = "views"
kind = "colmap"

[camera]
images = "images"
reference_image = "images/001.png"
baseline_image = "images/002.png"
baseline_m = 0.25
"""


def make_colmap(folder: Path, toml: str = COLMAP, count: int = 3) -> Path:
    (folder / "images").mkdir(parents=True)
    for i in range(count):
        cv2.imwrite(str(folder / "images" / f"{i:03d}.png"), np.full((32, 40), 40 * i, np.uint8))
    (folder / "dataset.toml").write_text(toml)
    return folder


def test_colmap_dataset_and_its_errors(tmp_path):
    dataset = load(make_colmap(tmp_path / "ok"))
    assert [p.name for p in dataset.images] == ["000.png", "001.png", "002.png"]
    assert dataset.reference_image.name == "001.png" and dataset.image_size == (40, 32)
    assert dataset.intrinsics is None and dataset.model is None
    cases = [
        (COLMAP.replace('images = "images"', 'images = "pictures"'), "camera.images", "at least 2"),
        (COLMAP.replace('"images/002.png"', '"elsewhere.png"'), "camera.baseline_image", "not found"),
        (COLMAP.replace("baseline_m = 0.25", "baseline_m = 0"), "camera.baseline_m", "positive"),
        (COLMAP.replace('baseline_image = "images/002.png"\n', ""), "camera.baseline_image", "needs it"),
        (COLMAP + 'model = "sparse/0"\n', "camera.model", "not found"),
        (COLMAP.replace('baseline_image = "images/002.png"\nbaseline_m = 0.25\n', "")
         + "[arm]\nreach_m = 2.3\nT_arm_from_camera = [1,0,0,0, 0,0,1,0, 0,-1,0,1.2, 0,0,0,1]\n",
         "camera.baseline_m", "metric scale"),
    ]
    for index, (toml, field, words) in enumerate(cases):
        folder = make_colmap(tmp_path / f"bad{index}", toml)
        with pytest.raises(DatasetError) as raised:
            load(folder)
        assert raised.value.field == field and words in raised.value.message, str(raised.value)
    # the same set with the ground's height instead of the baseline loads (the camera's height gives the scale)
    ground = COLMAP.replace('baseline_image = "images/002.png"\nbaseline_m = 0.25\n', "") + \
        "[arm]\nreach_m = 2.3\nT_arm_from_camera = [1,0,0,0, 0,0,1,0, 0,-1,0,1.2, 0,0,0,1]\nground_z_m = -0.8\n"
    assert load(make_colmap(tmp_path / "ground", ground)).arm.ground_z_m == -0.8
    folder = make_colmap(tmp_path / "nomodel", COLMAP + 'model = "sparse/0"\n')
    (folder / "sparse" / "0").mkdir(parents=True)
    (folder / "sparse" / "0" / "cameras.txt").write_text("")
    with pytest.raises(DatasetError, match="lacks images.txt"):
        load(folder)


def test_cli_reports_a_dataset_error_with_exit_code_2(tmp_path, capsys):
    from reports.cli import main

    bad = tmp_path / "scenes.toml"
    bad.write_text('[[scene]]\nname = "a"\nseed = "one"\n')
    code = main(["render-scenes", "--from", str(bad), "--out", str(tmp_path / "out")])
    assert code == 2
    message = capsys.readouterr().err
    assert "scenes.toml" in message and "scene[0].seed" in message and "integer" in message
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_middlebury_downloader_parses_calib_and_says_when_offline(tmp_path, monkeypatch, capsys):
    import tomllib

    from datasets import download_middlebury

    calib = download_middlebury.parse_calib((DATASETS / "middlebury2014_Q" / "Adirondack" / "calib.txt").read_text())
    assert calib["baseline"] == 176.252 and calib["doffs"] == 53.271 and calib["ndisp"] == 73
    camera = tomllib.loads(download_middlebury.dataset_toml("Adirondack", calib))["camera"]
    shipped = load(DATASETS / "middlebury2014_Q" / "Adirondack")
    assert camera["fx"] == shipped.intrinsics.fx and camera["baseline_m"] == shipped.baseline_m
    monkeypatch.setattr(download_middlebury, "BASE_URL", "http://127.0.0.1:9/nothing")
    assert download_middlebury.main(["--out", str(tmp_path), "--scenes", "Piano"]) == 1
    assert "needs internet" in capsys.readouterr().err
    assert not list(tmp_path.rglob("*.part"))


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=3, max_size=3), st.lists(st.floats(-5, 5), min_size=3, max_size=3),
       st.floats(1.01, 3.0))
def test_rigid_check_accepts_rotations_and_refuses_scaling(rotation_vector, translation, scale):
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotation_vector).as_matrix()
    T[:3, 3] = translation
    assert datasets.rigid_transform_problem(T) is None
    scaled = T.copy()
    scaled[:3, :3] *= scale
    assert "orthonormal" in datasets.rigid_transform_problem(scaled)


def test_a_self_mask_loads_and_one_of_another_size_is_refused(tmp_path):
    folder = make_stereo(tmp_path / "d", GOOD.replace('baseline_m = 0.3', 'baseline_m = 0.3\nself_mask = "mask.png"'))
    cv2.imwrite(str(folder / "mask.png"), np.zeros((32, 32), np.uint8))
    dataset = load(folder)
    assert dataset.self_mask == (folder / "mask.png").resolve()
    before = dataset.fingerprint()
    cv2.imwrite(str(folder / "mask.png"), np.full((32, 32), 255, np.uint8))
    assert load(folder).fingerprint() != before  # the mask is an input of the run
    cv2.imwrite(str(folder / "mask.png"), np.zeros((48, 32), np.uint8))
    with pytest.raises(DatasetError, match="differs from the left") as raised:
        load(folder)
    assert raised.value.field == "camera.self_mask"
    (folder / "mask.png").unlink()
    with pytest.raises(DatasetError) as raised:
        load(folder)
    assert raised.value.field == "camera.self_mask" and "not found" in raised.value.message


def test_the_ground_height_is_read_from_the_arm_section(tmp_path):
    folder = make_stereo(tmp_path / "d", GOOD.replace("reach_m = 2.3", "reach_m = 2.3\nground_z_m = -0.8"))
    assert load(folder).arm.ground_z_m == -0.8
    assert load(make_stereo(tmp_path / "e")).arm.ground_z_m is None
    folder = make_stereo(tmp_path / "f", GOOD.replace("reach_m = 2.3", 'reach_m = 2.3\nground_z_m = "low"'))
    with pytest.raises(DatasetError) as raised:
        load(folder)
    assert raised.value.field == "arm.ground_z_m"
