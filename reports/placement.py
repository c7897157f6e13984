"""The placement check in the reports: each target's `placement` record, its marks on the ranked map, and the
report page with the contact patches on the image and the arm's pose in a side view.

Part of the reports stage of the flow (images -> reconstruction -> segmentation -> measurement -> TIndex ->
reports); the check itself is pipeline/measurement/placement.py, the record's format reports/results.py.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from reports.results import clean_number


def placement_record(target) -> dict | None:
    """results.json `placement` of a Target (None when the check did not run): arm frame, metres, degrees."""
    placement = getattr(target, "placement", None)
    if placement is None:
        return None
    patch = placement.patch

    def vector(v, digits):
        return None if v is None else [clean_number(x, digits) for x in np.asarray(v, dtype=float).reshape(-1)]

    obstacle = placement.obstacle
    return {
        "feasible": bool(placement.feasible), "reason": placement.reason,
        "contact_arm_m": vector(patch.centre, 4) if patch else None,
        "normal_arm": vector(patch.normal, 4) if patch else None,
        "tilt_deg": clean_number(patch.tilt_deg, 2) if patch else None,
        "roughness_mm": clean_number(patch.roughness_rms_mm, 2) if patch else None,
        "roughness_max_mm": clean_number(patch.roughness_max_mm, 2) if patch else None,
        "coverage": clean_number(patch.coverage, 3) if patch else None,
        "clearance_cm": clean_number(100 * placement.clearance_m, 2) if placement.clearance_m is not None else None,
        "obstacle": None if obstacle is None else ("ground" if obstacle == 0 else int(obstacle)),
        "arm_part": placement.part,
        "joints_deg": vector(np.degrees(placement.joints_rad), 3) if placement.joints_rad is not None else None,
        "solutions": int(placement.solutions),
    }


def add_placement(record: dict, target) -> None:
    """Add `placement` and `placeable` (touchable and feasible) to a scored target record."""
    record["placement"] = placement_record(target)
    feasible = bool(record["placement"] and record["placement"]["feasible"])
    record["placeable"] = bool(record.get("touchable")) and feasible


def arm_record(dataset) -> dict | None:
    """results.json `arm_model`: the model the placement used ({name, approximate, chosen_by})."""
    if dataset.arm is None:
        return None
    from pipeline.measurement.placement import model_for

    model, note = model_for(dataset)
    return {"name": model.name, "approximate": bool(model.approximate),
            "chosen_by": "reach" if note else "dataset.toml"}


def draw_placement_marks(ax, results: Mapping) -> list:
    """On the ranked map (cm, arm frame from above): an x at each contact point, a green star on the feasible
    ones; gids "contact-<id>", "placeable-<id>" (feasible and touchable get the filled star). Returns the
    legend handles (none when no target has a placement)."""
    from matplotlib.lines import Line2D

    shown = False
    for target in results.get("targets") or []:
        placement = target.get("placement")
        if not placement or placement.get("contact_arm_m") is None:
            continue
        shown = True
        x, y = 100 * placement["contact_arm_m"][0], 100 * placement["contact_arm_m"][1]
        ax.plot([x], [y], marker="x", color="k", markersize=5, linewidth=0, zorder=9, gid=f"contact-{target['id']}")
        if placement["feasible"]:
            filled = bool(target.get("placeable"))
            ax.plot([x], [y], marker="*", markersize=13, linewidth=0, zorder=9, markeredgecolor="darkgreen",
                    markerfacecolor="limegreen" if filled else "none", gid=f"placeable-{target['id']}")
    if not shown:
        return []
    return [Line2D([], [], marker="x", color="k", linestyle="", label="contact point"),
            Line2D([], [], marker="*", linestyle="", markersize=11, markeredgecolor="darkgreen",
                   markerfacecolor="none", label="placement feasible"),
            Line2D([], [], marker="*", linestyle="", markersize=11, markeredgecolor="darkgreen",
                   markerfacecolor="limegreen", label="placeable (touchable + feasible)")]


def _disc_pixels(centre, normal, radius, T_camera_from_arm, K, count=48) -> np.ndarray:
    from pipeline.measurement.contact import plane_basis

    e1, e2 = plane_basis(normal)
    angles = np.linspace(0, 2 * np.pi, count)
    rim = centre + radius * (np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2)
    camera = rim @ T_camera_from_arm[:3, :3].T + T_camera_from_arm[:3, 3]
    uv = camera @ K.T
    return uv[:, :2] / uv[:, 2:3]


def placement_figure(results: Mapping, image: np.ndarray | None, T_arm_from_camera, K, cloud_points=None,
                     contact_diameter_m: float = 0.045, shown: int = 4):
    """The report page: (left) the image with each contact patch's rim, green when feasible, red otherwise;
    (right) side views of the arm's pose for up to `shown` feasible targets, best rank first, over the scene's
    points within 5 cm of the arm's plane. None when no target has a contact patch. Gids: "patch-<id>",
    "arm-<id>"."""
    from matplotlib.figure import Figure

    from pipeline.measurement.arm import arm_model, forward

    targets = [t for t in results.get("targets") or [] if (t.get("placement") or {}).get("contact_arm_m")]
    if not targets:
        return None
    fig = Figure(figsize=(11, 8.5))
    fig.suptitle(f"{results.get('dataset', '')}: contact patches and arm poses "
                 f"({(results.get('arm_model') or {}).get('name', '?')} arm model, approximate)", fontsize=11)
    ax = fig.add_axes((0.03, 0.08, 0.5, 0.82))
    if image is not None:   # at half resolution (pixel coordinates kept): the page is a sketch, not the record
        height, width = image.shape[:2]
        ax.imshow(image[::2, ::2], cmap="gray" if image.ndim == 2 else None, interpolation="none",
                  extent=(-0.5, width - 0.5, height - 0.5, -0.5))
        T = np.linalg.inv(np.asarray(T_arm_from_camera, dtype=float))
        for target in targets:
            placement = target["placement"]
            uv = _disc_pixels(np.array(placement["contact_arm_m"]), np.array(placement["normal_arm"]),
                              contact_diameter_m / 2, T, np.asarray(K, dtype=float))
            colour = "lime" if placement["feasible"] else "red"
            ax.plot(uv[:, 0], uv[:, 1], color=colour, linewidth=1.2, gid=f"patch-{target['id']}")
            ax.text(uv[:, 0].max() + 4, uv[:, 1].mean(), f"#{target['rank']} {placement['reason'] or 'ok'}",
                    color=colour, fontsize=6)
    ax.set_axis_off()
    ax.set_title("contact patches (green: feasible; red: the reason)", fontsize=9)
    feasible = sorted([t for t in targets if t["placement"]["feasible"]], key=lambda t: t["rank"])[:shown]
    model = arm_model(results["arm_model"]["name"]) if feasible and results.get("arm_model") else None
    for index, target in enumerate(feasible if model is not None else []):
        side = fig.add_axes((0.58, 0.08 + (shown - 1 - index) * 0.82 / shown, 0.4, 0.82 / shown - 0.04))
        pose = forward(model, np.radians(target["placement"]["joints_deg"]))
        u = np.array([np.sin(pose.joints_rad[0]), np.cos(pose.joints_rad[0]), 0.0])
        m = np.cross(u, [0.0, 0.0, 1.0])
        if cloud_points is not None and len(cloud_points):
            near = np.flatnonzero((np.abs(cloud_points @ m) < 0.05) & (cloud_points @ u > -0.2))
            near = near[:: max(1, len(near) // 3000)]   # at most ~3000 points a view
            side.plot(cloud_points[near] @ u, cloud_points[near, 2], ".", markersize=1, color="0.6",
                      rasterized=True)
        chain = np.array([[0, 0, 0], pose.shoulder, pose.elbow, pose.wrist, pose.turret, pose.tool])
        side.plot(chain @ u, chain[:, 2], "-o", color="tab:blue", markersize=3, gid=f"arm-{target['id']}")
        side.set_aspect("equal")
        side.tick_params(labelsize=6)
        side.set_title(f"#{target['rank']} rock {target['id']}: clearance {target['placement']['clearance_cm']} cm, "
                       f"joints {target['placement']['joints_deg']} deg", fontsize=7)
    return fig
