"""The placement check (pipeline/measurement/placement.py and its parts), its dataset fields and its output.

Geometry tests use point clouds sampled from known shapes (a box, a sphere, slabs) on a grid with 1 mm Gaussian
noise, in the arm frame of the shipped MSL-like model (shoulder 0.8 m above the ground): the real patch search,
plane fit, inverse kinematics and KD-tree clearance run on them, and each expected figure follows from the
shape. The output tests read the shared `touchability run` batch over a rendered scene (tests/conftest.py).
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from datasets import DatasetError, InstrumentConfig, load
from pipeline.measurement.arm import arm_model, forward, inverse, pose_error
from pipeline.measurement.clearance import SceneCloud
from pipeline.measurement.contact import (SUPPORT, StereoNoise, best_patch, candidate_patches, fit_plane,
                                          quadric_normal, steadied)
from pipeline.measurement.placement import REASONS, model_for, place

GROUND_Z = -0.8
UP = np.array([0.0, 0.0, 1.0])
MSL = arm_model("msl_like")
INSTRUMENT = InstrumentConfig()


def _grid(x_range, y_range, step):
    xs = np.arange(x_range[0], x_range[1] + 1e-9, step)
    ys = np.arange(y_range[0], y_range[1] + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys)
    return gx.ravel(), gy.ravel()


def _noisy(points, rng, sigma=0.001):
    return points + rng.normal(0.0, sigma, points.shape)


def _ground(rng, centre=(0.0, 1.2), half=0.5):
    x, y = _grid((centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half), 0.01)
    return _noisy(np.stack([x, y, np.full_like(x, GROUND_Z)], 1), rng)


def _box(rng, centre=(0.0, 1.2), half=0.1, height=0.15, step=0.003):
    x, y = _grid((centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half), step)
    top = np.stack([x, y, np.full_like(x, GROUND_Z + height)], 1)
    s, z = _grid((-half, half), (GROUND_Z, GROUND_Z + height), step)
    front = np.stack([centre[0] + s, np.full_like(s, centre[1] - half), z], 1)   # the side the cameras see
    return _noisy(np.concatenate([top, front]), rng)


def _slab(rng, centre, tilt_deg, half=0.15, step=0.003):
    """A flat square plate through `centre`, its normal tilted tilt_deg from +Z about +X."""
    s, t = _grid((-half, half), (-half, half), step)
    angle = math.radians(tilt_deg)
    plate = np.stack([s, t * math.cos(angle), t * math.sin(angle)], 1) + np.asarray(centre)
    return _noisy(plate, rng)


def _place(rock, others=(), rng=None):
    scene_points = np.concatenate([rock, *[p for _, p in others], _ground(rng)])
    scene = SceneCloud.build(scene_points, [(1, rock), *others], radius_m=MSL.reach_m + 0.5)
    return place(rock, UP, MSL, INSTRUMENT, scene)


def test_a_flat_topped_box_gives_tilt_zero_and_roughness_at_the_noise_level():
    rng = np.random.default_rng(1)
    placement = _place(_box(rng), rng=rng)
    patch = placement.patch
    assert patch.tilt_deg < 1.0
    assert 0.7 < patch.roughness_rms_mm < 1.3   # the 1 mm noise
    assert patch.coverage > 0.95
    assert patch.centre[2] == pytest.approx(GROUND_Z + 0.15, abs=0.002)
    assert placement.feasible and placement.reason is None
    assert placement.clearance_m > 0.0 and placement.solutions >= 1
    assert pose_error(MSL, placement.joints_rad, patch.centre, -patch.normal)[0] < 1e-6


def test_a_sphere_gives_its_top():
    rng = np.random.default_rng(2)
    centre, radius = np.array([0.1, 1.3, GROUND_Z + 0.05]), 0.1
    theta, phi = _grid((0.0, 2 * np.pi), (0.0, np.radians(80)), 0.02)   # the upper cap, ~1.5..3 mm apart
    directions = np.stack([np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)], 1)
    points = _noisy(centre + radius * directions, rng)
    patch = best_patch(candidate_patches(points, UP, INSTRUMENT), INSTRUMENT)
    top = centre + radius * UP
    assert np.linalg.norm(patch.centre[:2] - top[:2]) < 0.012
    assert patch.tilt_deg < 6.0
    # the normal points through the sphere's centre, wherever the patch sits
    towards = (patch.centre - centre) / np.linalg.norm(patch.centre - centre)
    assert math.degrees(math.acos(np.clip(towards @ patch.normal, -1, 1))) < 3.0


def test_a_slab_tilted_35_degrees_fails_on_tilt_and_a_20_degree_one_passes():
    rng = np.random.default_rng(3)
    steep = _place(_slab(rng, (0.0, 1.2, GROUND_Z + 0.2), 35.0), rng=rng)
    assert steep.reason == "too tilted" and not steep.feasible
    assert steep.patch.tilt_deg == pytest.approx(35.0, abs=1.5)
    gentle = _place(_slab(rng, (0.0, 1.2, GROUND_Z + 0.2), 15.0), rng=rng)
    assert gentle.patch.tilt_deg == pytest.approx(15.0, abs=1.5) and gentle.reason != "too tilted"


def test_a_rough_top_fails_on_roughness():
    rng = np.random.default_rng(4)
    box = _box(rng)
    top = box[:, 2] > GROUND_Z + 0.14
    box[top, 2] += rng.normal(0.0, 0.008, top.sum())   # 8 mm of relief, beyond the 5 mm limit
    placement = _place(box, rng=rng)
    assert placement.reason == "too rough" and placement.patch.roughness_rms_mm > 5.0


def test_a_rock_under_another_ones_overhang_fails_on_collision():
    rng = np.random.default_rng(5)
    rock = _box(rng)
    open_sky = _place(rock, rng=rng)
    assert open_sky.feasible
    overhang = _slab(rng, (0.0, 1.2, GROUND_Z + 0.15 + 0.12), 0.0, half=0.12)   # 12 cm above the top
    covered = _place(rock, [(2, overhang)], rng=rng)
    assert covered.reason == "collision" and not covered.feasible
    assert covered.obstacle == 2 and covered.clearance_m < 0


def test_fit_plane_ignores_outliers():
    rng = np.random.default_rng(6)
    x, y = _grid((-0.02, 0.02), (-0.02, 0.02), 0.002)
    points = _noisy(np.stack([x, y, 0.3 * x], 1), rng, 0.0005)
    points[:20, 2] += 0.03   # 20 mismatched pixels, 3 cm off
    _, normal, _ = fit_plane(points)
    expected = np.array([-0.3, 0.0, 1.0]) / math.hypot(0.3, 1.0)
    assert math.degrees(math.acos(abs(normal @ expected))) < 1.0


@pytest.mark.parametrize("name", ["msl_like", "generic_5dof"])
def test_inverse_kinematics_round_trips_over_1000_random_poses(name):
    model = arm_model(name)
    rng = np.random.default_rng(7)
    for _ in range(1000):
        joints = rng.uniform(model.limits_rad[:, 0], model.limits_rad[:, 1])
        pose = forward(model, joints)
        result = inverse(model, pose.tool, pose.approach)
        assert result.reason is None and len(result.solutions)
        for solution in result.solutions:
            position, angle = pose_error(model, solution, pose.tool, pose.approach)
            assert position < 1e-3 and math.degrees(angle) < 0.5
        assert np.abs((result.solutions - joints + np.pi) % (2 * np.pi) - np.pi).sum(axis=1).min() < 1e-6


def test_damped_least_squares_with_a_lateral_offset_round_trips():
    model = dataclasses.replace(arm_model("msl_like"), lateral_offset_m=0.08)
    rng = np.random.default_rng(8)
    solved = 0
    for _ in range(25):
        joints = rng.uniform(model.limits_rad[:, 0], model.limits_rad[:, 1])
        pose = forward(model, joints)
        result = inverse(model, pose.tool, pose.approach)
        for solution in result.solutions:
            position, angle = pose_error(model, solution, pose.tool, pose.approach)
            assert position < 1e-3 and math.degrees(angle) < 0.5
        solved += len(result.solutions) > 0
    assert solved >= 22


def test_an_unreachable_pose_says_why():
    assert inverse(MSL, [0.0, 3.5, GROUND_Z], -UP).reason == "out of reach"
    narrow = dataclasses.replace(MSL, limits_rad=np.radians([[-10, 10], [-100, 100], [-170, 170], [-170, 170],
                                                             [-175, 175]]))
    to_the_side = inverse(narrow, [1.2, 0.2, GROUND_Z + 0.1], -UP)   # 80 deg to the right: azimuth limit
    assert to_the_side.reason == "joint limit" and to_the_side.unlimited > 0
    assert inverse(narrow, [0.0, 1.2, GROUND_Z + 0.1], -UP).reason is None


def test_arm_models_ship_marked_approximate_with_sources():
    for name in ("msl_like", "generic_5dof"):
        model = arm_model(name)
        assert model.approximate and model.sources
        assert len(model.joint_names) == 5
    with pytest.raises(KeyError, match="msl_like"):
        arm_model("../../etc/passwd")


def test_instrument_and_arm_model_are_read_and_checked(tmp_path):
    from test_datasets_load import GOOD, make_stereo

    toml = GOOD.replace("[arm]\n", '[arm]\nmodel = "generic_5dof"\n') + (
        "\n[instrument]\ncontact_diameter_m = 0.03\nmax_tilt_deg = 15\n")
    dataset = load(make_stereo(tmp_path / "good", toml))
    assert dataset.arm.model == "generic_5dof"
    assert dataset.instrument == InstrumentConfig(contact_diameter_m=0.03, max_tilt_deg=15.0, max_roughness_mm=5.0)
    assert model_for(dataset)[0].name == "generic_5dof" and model_for(dataset)[1] is None
    assert load(make_stereo(tmp_path / "plain")).instrument == InstrumentConfig()
    for field, text in (("instrument.max_tilt_deg", "\n[instrument]\nmax_tilt_deg = 95\n"),
                        ("instrument.contact_diameter_m", "\n[instrument]\ncontact_diameter_m = -1\n")):
        with pytest.raises(DatasetError) as raised:
            load(make_stereo(tmp_path / field, GOOD + text))
        assert raised.value.field == field
    with pytest.raises(DatasetError) as raised:
        load(make_stereo(tmp_path / "path", GOOD.replace("[arm]\n", '[arm]\nmodel = "../arms/x"\n')))
    assert raised.value.field == "arm.model"
    unknown = load(make_stereo(tmp_path / "unknown", GOOD.replace("[arm]\n", '[arm]\nmodel = "canadarm"\n')))
    with pytest.raises(DatasetError) as raised:
        model_for(unknown)
    assert raised.value.field == "arm.model" and "msl_like" in str(raised.value)


@pytest.mark.slow   # its fixture, the shared batch run, costs ~18 s (test_reports_end_to_end builds it in `make test`)
def test_run_writes_placement_and_placeable(batch):
    from conftest import SCENE

    from reports.placement import draw_placement_marks
    from reports.results import validate

    folder = batch["out"] / SCENE
    results = json.loads((folder / "results.json").read_text())
    validate(results)
    assert results["arm_model"] == {"name": "generic_5dof", "approximate": True, "chosen_by": "reach"}
    placements = [t["placement"] for t in results["targets"]]
    assert all(p is not None and (p["reason"] in REASONS or p["feasible"]) for p in placements)
    assert any(p["feasible"] for p in placements)
    for target in results["targets"]:
        assert target["placeable"] == (target["touchable"] and target["placement"]["feasible"])
    timings = json.loads((folder / "timings.json").read_text())
    assert all(r["placement"] is not None for r in timings["rocks"].values())
    # the map's marks: one contact x per patch found, a star per feasible placement
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    draw_placement_marks(ax, results)
    gids = {line.get_gid() for line in ax.lines}
    assert {f"placeable-{t['id']}" for t in results["targets"] if t["placement"]["feasible"]} <= gids
    assert sum(g.startswith("contact-") for g in gids) == sum(p["contact_arm_m"] is not None for p in placements)
    broken = json.loads(json.dumps(results))
    broken["targets"][0]["placeable"] = not broken["targets"][0]["placeable"]
    with pytest.raises(ValueError, match="placeable"):
        validate(broken)


def test_the_batched_plain_fits_equal_the_one_by_one_fit():
    from pipeline.measurement import contact

    rng = np.random.default_rng(9)
    points = rng.normal(size=(3000, 3)) * [0.1, 0.1, 0.02] + [0.3, 1.5, -0.7]
    vertical = np.array([0.05, 0.02, 1.0]) / np.linalg.norm([0.05, 0.02, 1.0])
    members = [rng.choice(3000, size=int(rng.integers(6, 200)), replace=False) for _ in range(20)]
    batched = contact._plain_patches(points, members, vertical, 0.0225, 0.0)
    for patch, member in zip(batched, members):
        single = contact._patch(points[member], vertical, 0.0225, 0.0, iterations=0)
        assert np.allclose(patch.centre, single.centre) and np.allclose(patch.normal, single.normal, atol=1e-9)
        assert patch.tilt_deg == pytest.approx(single.tilt_deg, abs=1e-6)
        assert patch.roughness_rms_mm == pytest.approx(single.roughness_rms_mm, abs=1e-6)
        assert patch.roughness_max_mm == pytest.approx(single.roughness_max_mm, abs=1e-6)
        assert patch.coverage == single.coverage and patch.points == single.points
        assert patch.normal_sigma_deg == pytest.approx(single.normal_sigma_deg, rel=1e-6)


def _tilted(degrees):
    angle = math.radians(degrees)
    return np.array([0.0, math.sin(angle), math.cos(angle)])


def test_pooling_weights_the_well_determined_neighbours_and_ignores_the_others():
    from pipeline.measurement.contact import Patch, pooled_patch

    rng = np.random.default_rng(10)
    x, y = _grid((-0.1, 0.1), (1.1, 1.3), 0.003)
    top = _noisy(np.stack([x, y, np.full_like(x, -0.6)], 1), rng)   # a level top, 1 mm noise

    def patch(centre, tilt, sigma, coverage=1.0):
        return Patch(centre=np.array(centre), normal=_tilted(tilt), tilt_deg=tilt, roughness_rms_mm=1.0,
                     roughness_max_mm=3.0, coverage=coverage, points=60, depth_m=0.0, normal_sigma_deg=sigma)

    # the ranked best: 6 deg off from few noisy points; two well-determined level neighbours 1 cm away; a
    # steep candidate beyond the contact radius and an uncovered one beside it: neither may count
    best = patch([0.0, 1.2, -0.6], 6.0, 3.0)
    neighbours = [patch([0.01, 1.2, -0.6], 0.0, 0.5), patch([-0.01, 1.2, -0.6], 0.0, 0.5)]
    ignored = [patch([0.05, 1.2, -0.6], 19.0, 0.2), patch([0.0, 1.21, -0.6], 19.0, 0.2, coverage=0.3)]
    pooled = pooled_patch(best, [best, *neighbours, *ignored], top, UP, INSTRUMENT)
    assert pooled.tilt_deg < 0.2   # the weights 1 / sigma^2: 6 deg x (1/9) / (8 + 1/9)
    assert np.linalg.norm(pooled.centre - best.centre) < 1e-3
    assert 0.7 < pooled.roughness_rms_mm < 1.3 and pooled.coverage > 0.95   # the points there, refitted
    alone = pooled_patch(best, [best, *ignored], top, UP, INSTRUMENT)
    assert alone is best


def test_pooling_leaves_a_flat_box_top_and_steadies_a_sparse_noisy_slab():
    rng = np.random.default_rng(11)
    box = _box(rng)
    candidates = candidate_patches(box, UP, INSTRUMENT)
    ranked, pooled = best_patch(candidates, INSTRUMENT), best_patch(candidates, INSTRUMENT, points_arm=box,
                                                                    vertical=UP)
    assert pooled.tilt_deg < 1.0 and ranked.tilt_deg < 1.0
    assert pooled.roughness_rms_mm == pytest.approx(ranked.roughness_rms_mm, abs=0.1)
    assert pooled.centre[2] == pytest.approx(GROUND_Z + 0.15, abs=0.002)
    # a far rock's flat top tilted 10 deg: ~60 points per disc (6 mm apart), 4 mm noise; over 12 draws the
    # pooled normal is nearer the true one than the ranked best's (the least-tilt choice favours a candidate
    # whose noise leans it towards the vertical). On a level top the two are alike (mean 1.8 / 1.9 deg).
    angle = math.radians(10.0)
    true = np.array([0.0, -math.sin(angle), math.cos(angle)])
    ranked_error, pooled_error = [], []
    for seed in range(12):
        draw = np.random.default_rng(100 + seed)
        s, t = _grid((-0.08, 0.08), (-0.08, 0.08), 0.006)
        top = _noisy(np.stack([s, 1.2 + t * math.cos(angle), -0.6 + t * math.sin(angle)], 1), draw, sigma=0.004)
        candidates = candidate_patches(top, UP, INSTRUMENT)
        for errors, patch in ((ranked_error, best_patch(candidates, INSTRUMENT)),
                              (pooled_error, best_patch(candidates, INSTRUMENT, points_arm=top, vertical=UP))):
            errors.append(math.degrees(math.acos(min(1.0, float(patch.normal @ true)))))
    assert np.mean(pooled_error) < 0.8 * np.mean(ranked_error)   # 3.8 against 5.5 deg


def test_a_quadric_gives_the_normal_at_the_centre_of_a_curved_patch():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.04, 0.04, (400, 2))
    x, y = xy[:, 0], xy[:, 1]
    offsets = np.stack([x, y, 0.001 + 0.1 * x - 0.05 * y + 2 * x * x + x * y - y * y], 1)
    normal = quadric_normal(offsets, UP, 0.03)
    expected = np.array([-0.1, 0.05, 1.0]) / np.linalg.norm([-0.1, 0.05, 1.0])
    assert np.allclose(normal, expected, atol=1e-9)
    assert quadric_normal(offsets[:11], UP, 0.03) is None   # too few points for six terms


def test_the_normal_is_steadied_by_a_wider_quadric_only_where_the_depth_noise_is_above_the_floor():
    """A 12 cm sphere's top 3.4 m from the camera, 4 mm apart, its depth noise smooth over ~1 cm (SGBM's is
    correlated over its block) and 8 mm along the rays: over 12 draws the steadied normal is nearer the
    sphere's normal at the patch centre than the pooled plane's. With a quiet pair nothing changes."""
    from scipy.ndimage import gaussian_filter

    sphere, camera = np.array([0.0, 3.0, -0.74]), np.array([0.0, 0.0, 1.0])
    axis = (sphere - camera) / np.linalg.norm(sphere - camera)
    depth = float((sphere - camera) @ axis)
    noisy = StereoNoise(camera, axis, focal_baseline=depth**2 * 0.25 / 0.008)
    quiet = StereoNoise(camera, axis, focal_baseline=depth**2 * 0.25 / 0.0005)
    pooled_error, steadied_error = [], []
    for seed in range(12):
        draw = np.random.default_rng(200 + seed)
        gx, gy = np.meshgrid(np.arange(-0.1, 0.1001, 0.004), np.arange(-0.1, 0.1001, 0.004))
        field = gaussian_filter(draw.normal(0.0, 1.0, gx.shape), 2.0)
        keep = (gx**2 + gy**2).ravel() < 0.1**2
        gx, gy, field = gx.ravel()[keep], gy.ravel()[keep], (field / field.std()).ravel()[keep]
        top = sphere + np.stack([gx, gy, np.sqrt(0.12**2 - gx**2 - gy**2)], 1)
        rays = (top - camera) / np.linalg.norm(top - camera, axis=1)[:, None]
        top = top + rays * (field * ((top - camera) @ axis) ** 2 * 0.25 / noisy.focal_baseline)[:, None]
        pooled = best_patch(candidate_patches(top, UP, INSTRUMENT), INSTRUMENT, points_arm=top, vertical=UP)
        assert steadied(pooled, top, UP, INSTRUMENT, quiet) is pooled
        same = best_patch(candidate_patches(top, UP, INSTRUMENT), INSTRUMENT, points_arm=top, vertical=UP,
                          noise=quiet)
        assert np.array_equal(same.normal, pooled.normal) and same.tilt_deg == pooled.tilt_deg
        steady = steadied(pooled, top, UP, INSTRUMENT, noisy)
        assert steady.tilt_deg == pytest.approx(math.degrees(math.acos(steady.normal @ UP)))
        assert np.array_equal(steady.centre, pooled.centre) and steady.roughness_rms_mm == pooled.roughness_rms_mm
        true = (pooled.centre - sphere) / np.linalg.norm(pooled.centre - sphere)
        for errors, patch in ((pooled_error, pooled), (steadied_error, steady)):
            errors.append(math.degrees(math.acos(min(1.0, float(patch.normal @ true)))))
    assert SUPPORT == 1.5 and np.mean(steadied_error) < 0.85 * np.mean(pooled_error)   # 4.9 against 6.3 deg


class _Lens:
    """A thin oblate spheroid (semi-axes 5, 5 and 1 cm) in the form the placement bench's truth reads: a
    centre, a rotation and the radius r(u) of each unit direction u (datasets/scene.py Rock)."""

    centre = np.zeros(3)
    rotation = np.eye(3)
    axes = np.array([0.05, 0.05, 0.01])

    def radius(self, u):
        return 1.0 / np.sqrt(np.sum((np.asarray(u) / self.axes) ** 2, axis=1))


def test_the_benchs_true_patch_is_the_first_surface_met_coming_down_the_normal():
    """On a 2 cm thick lens the line 4 cm below the disc leaves the rock again; the true patch is still the whole
    disc on the upper surface (it used to keep only the lines whose lower end was inside the rock)."""
    from reports.benchmarks.placement import _disc, _true_patch

    lens, radius = _Lens(), 0.0225
    centre = np.array([0.0, 0.0, 0.01])
    points = _true_patch(lens, centre, UP, radius)
    assert len(points) == len(_disc(centre, UP, radius))
    top = 0.01 * np.sqrt(1.0 - (points[:, 0] ** 2 + points[:, 1] ** 2) / 0.05**2)
    assert np.abs(points[:, 2] - top).max() < 1e-6
    below = _true_patch(lens, np.array([0.0, 0.0, 0.06]), UP, radius)   # the lens is out of reach below
    assert len(below) == 0


def test_the_plane_fits_median_is_numpys_to_the_bit():
    from pipeline.measurement.contact import _median

    rng = np.random.default_rng(7)
    for n in (*range(1, 40), 255, 256, 1001):
        values = rng.normal(0.0, 0.003, n)
        assert _median(values) == np.median(values)
    assert math.isnan(_median(np.array([])))


def test_the_candidates_discs_hold_every_point_within_the_radius_in_index_order():
    """`_disc_members` against a brute-force search, with centres at cell corners, edges and outside the points,
    for a reach of one cell and of more than one; `_cell_grid`'s cells are np.unique's."""
    from pipeline.measurement.contact import _cell_grid, _disc_members

    rng = np.random.default_rng(3)
    radius = 0.0225
    ab = rng.uniform(-0.1, 0.13, size=(4000, 2))
    grid = _cell_grid(ab, radius)
    ij = np.floor(ab / radius).astype(np.int64) - grid.low
    keys, cell, counts = np.unique(ij[:, 0] * grid.width + ij[:, 1], return_inverse=True, return_counts=True)
    assert np.array_equal(grid.keys, keys) and np.array_equal(grid.cell, cell.reshape(-1))
    assert np.array_equal(np.diff(grid.bounds), counts)
    assert np.array_equal(grid.by_cell, np.argsort(cell.reshape(-1), kind="stable"))
    centres = np.concatenate([rng.uniform(-0.1, 0.13, size=(40, 2)), [[0.0, 0.0], [radius, -radius], [0.3, 0.3]]])
    for reach in (radius, math.hypot(radius, 0.02)):   # the candidates' discs and the refit's wider search
        found = _disc_members(centres, reach, grid)
        for centre, members in zip(centres, found):
            expected = np.flatnonzero(((ab - centre) ** 2).sum(axis=1) <= reach * reach)
            assert np.array_equal(members, expected)
        assert len(found[-1]) == 0
    assert _disc_members(np.zeros((0, 2)), radius, grid) == []


def test_the_clearance_cache_measures_a_repeated_capsule_once_and_changes_nothing():
    """pose_clearance with a cache kept over poses: the same Clearance as without; the instrument's approach,
    the same in every solution, is searched once (its key is in the cache after the first pose)."""
    from pipeline.measurement.arm import forward, inverse
    from pipeline.measurement.clearance import pose_clearance
    from pipeline.measurement.placement import capsules

    rng = np.random.default_rng(5)
    rock = _box(rng)
    overhang = _slab(rng, (0.0, 1.2, GROUND_Z + 0.15 + 0.12), 0.0, half=0.12)
    scene = SceneCloud.build(np.concatenate([rock, overhang, _ground(rng)]), [(1, rock), (2, overhang)],
                             radius_m=MSL.reach_m + 0.5)
    contact, normal = np.array([0.0, 1.2, GROUND_Z + 0.15]), np.array([0.0, 0.0, 1.0])
    solutions = inverse(MSL, contact, -normal).solutions
    assert len(solutions) >= 2
    cache = {}
    for joints in solutions:
        parts = capsules(MSL, forward(MSL, joints), contact, normal, INSTRUMENT)
        assert pose_clearance(scene, parts, cache=cache) == pose_clearance(scene, parts)
    assert len(cache) < 4 * len(solutions)   # the approach's one entry serves every pose
    assert sum(key[0] == "instrument" for key in cache) == 1
