"""`load(path) -> Dataset`: read and check a dataset.toml (format: datasets/README.md).

Every problem is a DatasetError naming the file and the field, raised before any work starts.
"""
from __future__ import annotations

import glob
import itertools
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from datasets.errors import DatasetError
from datasets.images import check_image_header, checked_image_size
from datasets.model import (MAX_MEGAPIXELS, ArmConfig, Dataset, InstrumentConfig, Intrinsics, ScienceEntry,
                            TruthRock)

KINDS = ("stereo", "colmap", "pds")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")
SV_RANGE = (0.0, 9999.0)
TRUTH_ROCK_KEYS = ("id", "pixel", "centroid_arm_m", "length_m", "width_m", "height_m", "footprint_area_m2", "sv")
# A dataset name is one output folder: one safe path component (datasets/README.md, "What a dataset may not do").
NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")


def name_problem(name: str) -> str | None:
    """None if `name` may name a dataset (and so its output folder), else what is wrong with it."""
    if NAME.fullmatch(name):
        return None
    return (f"{name!r} is not a safe folder name: use 1 to 100 ASCII letters, digits, '.', '_' or '-', "
            "not starting with '.'")


class _Reader:
    """Typed access to one parsed TOML file; every failure names the file and the dotted field."""

    def __init__(self, path: Path, table: dict[str, Any], root: Path | None = None):
        self.path = path
        self.table = table
        self.root = root or path.parent
        """The dataset's folder: every file the dataset names must resolve inside it."""

    def error(self, field: str | None, message: str) -> DatasetError:
        return DatasetError(self.path, field, message)

    def section(self, name: str, *, required: bool) -> dict[str, Any] | None:
        value = self.table.get(name)
        if value is None:
            if required:
                raise self.error(f"[{name}]", "missing section")
            return None
        if not isinstance(value, dict):
            raise self.error(f"[{name}]", "must be a table (a [section])")
        return value

    def get(self, section: dict | None, prefix: str, key: str, *, required: bool, default: Any = None) -> Any:
        if section is None or key not in section:
            if required:
                raise self.error(f"{prefix}.{key}" if prefix else key, "missing key")
            return default
        return section[key]

    def number(self, section: dict | None, prefix: str, key: str, *, required: bool = True,
               default: float | None = None, positive: bool = False) -> float | None:
        value = self.get(section, prefix, key, required=required, default=default)
        if value is None:
            return None
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number, got {value!r}")
        if _finite(value) is None:
            raise self.error(name, f"must be a finite number, got {value!r}")
        value = float(value)
        if positive and value <= 0:
            raise self.error(name, f"must be positive, got {value!r}")
        return value

    def integer(self, section: dict | None, prefix: str, key: str, *, required: bool = False) -> int | None:
        value = self.get(section, prefix, key, required=required)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"{prefix}.{key}", f"must be an integer, got {value!r}")
        return int(value)

    def string(self, section: dict | None, prefix: str, key: str, *, required: bool = True,
               default: str | None = None) -> str | None:
        value = self.get(section, prefix, key, required=required, default=default)
        if value is None:
            return None
        if not isinstance(value, str) or not value:
            raise self.error(f"{prefix}.{key}" if prefix else key, f"must be a non-empty string, got {value!r}")
        return value

    def boolean(self, section: dict | None, prefix: str, key: str, default: bool) -> bool:
        value = self.get(section, prefix, key, required=False, default=default)
        if not isinstance(value, bool):
            raise self.error(f"{prefix}.{key}", f"must be true or false, got {value!r}")
        return value

    def file(self, section: dict | None, prefix: str, key: str, *, required: bool = True) -> Path | None:
        name = self.string(section, prefix, key, required=required)
        if name is None:
            return None
        path = self.inside(name, f"{prefix}.{key}")
        if not path.exists():
            raise DatasetError(path, f"{prefix}.{key}", f"file named in {self.path.name} not found")
        return path

    def inside(self, name: str | Path, field: str) -> Path:
        """`name` (relative to dataset.toml) resolved, symlinks followed; DatasetError unless it lies in the folder."""
        if Path(name).is_absolute():
            raise self.error(field, f"{str(name)!r} is an absolute path; name files relative to the dataset folder")
        return self.check_inside(self.path.parent / name, field, name)

    def check_inside(self, path: Path, field: str, name: str | Path | None = None) -> Path:
        """`path` resolved if it lies in the dataset's folder, else a DatasetError naming dataset.toml."""
        name = str(path if name is None else name)
        try:
            resolved = path.resolve()
            resolved.exists()  # a name too long for the file system raises here
        except (OSError, ValueError, RuntimeError) as error:  # a NUL byte, a symlink loop
            raise self.error(field, f"{name!r} is not a usable file name ({error})") from None
        if not resolved.is_relative_to(self.root):
            raise self.error(field, f"{name!r} resolves to {resolved}, outside the dataset folder {self.root}")
        return resolved

    def transform(self, section: dict | None, prefix: str, key: str, *, required: bool) -> np.ndarray | None:
        value = self.get(section, prefix, key, required=required)
        if value is None:
            return None
        name = f"{prefix}.{key}"
        if not isinstance(value, list) or len(value) != 16:
            count = len(value) if isinstance(value, list) else "not a list"
            raise self.error(name, f"must be a list of 16 numbers (a 4x4 row-major matrix), got {count}")
        if any(_finite(v) is None for v in value):
            raise self.error(name, "all 16 entries must be finite numbers")
        matrix = np.asarray(value, dtype=np.float64).reshape(4, 4)
        problem = rigid_transform_problem(matrix)
        if problem:
            raise self.error(name, f"is not a rigid transform: {problem}")
        return matrix


def _finite(value: Any) -> float | None:
    """float(value) for a finite int or float (not a bool), else None (also for an int too large for a float)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        value = float(value)
    except OverflowError:
        return None
    return value if math.isfinite(value) else None


def rigid_transform_problem(matrix: np.ndarray, tolerance: float = 1e-4) -> str | None:
    """None if `matrix` is a 4x4 rotation + translation (in metres), else what is wrong with it."""
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        return f"last row must be 0 0 0 1, got {matrix[3].tolist()}"
    rotation = matrix[:3, :3]
    error = float(np.abs(rotation.T @ rotation - np.eye(3)).max())
    if error > tolerance:
        return f"the 3x3 part is not orthonormal (|R^T R - I| = {error:.2g})"
    if np.linalg.det(rotation) < 0:
        return "the 3x3 part is a reflection (determinant -1), not a rotation"
    return None


def read_document(path: Path, kind: str = "TOML") -> Any:
    """A TOML or JSON file, parsed; a DatasetError naming the file if it cannot be read or parsed."""
    parse, syntax_error = (tomllib.loads, tomllib.TOMLDecodeError) if kind == "TOML" else (json.loads, json.JSONDecodeError)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise DatasetError(path, None, f"cannot read ({getattr(error, 'strerror', None) or error})") from None
    try:
        return parse(text)
    except (syntax_error, ValueError, RecursionError) as error:  # ValueError: an integer of over 4300 digits
        raise DatasetError(path, None, f"not valid {kind}: {error}") from None


def _read_toml(path: Path) -> dict[str, Any]:
    return read_document(path, "TOML")


def _intrinsics(reader: _Reader, camera: dict, *, required: bool) -> Intrinsics | None:
    present = [k for k in ("fx", "fy", "cx", "cy") if k in camera]
    if not present and not required:
        return None
    fx = reader.number(camera, "camera", "fx", positive=True)
    # Square pixels unless told otherwise: most rectified pairs say only one focal length.
    fy = reader.number(camera, "camera", "fy", required=False, default=fx, positive=True)
    cx = reader.number(camera, "camera", "cx")
    cy = reader.number(camera, "camera", "cy")
    return Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)


def _calibration_intrinsics(path: Path) -> tuple[Intrinsics, float]:
    """K1 and |T| of an OpenCV FileStorage stereo calibration (K1 D1 K2 D2 R T, optional image size)."""
    import cv2

    unreadable = DatasetError(path, "camera.calibration", "cannot be read as an OpenCV FileStorage file")
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):  # not YAML, XML or JSON at all
        raise unreadable from None
    if not storage.isOpened():
        raise unreadable
    try:
        matrices = {}
        for key in ("K1", "D1", "K2", "D2", "R", "T"):
            node = storage.getNode(key)
            matrix = None if node.empty() else node.mat()
            if matrix is None:
                raise DatasetError(path, key, "missing in the stereo calibration (needs K1 D1 K2 D2 R T)")
            matrices[key] = matrix
    except cv2.error:  # its top level is not a map
        raise unreadable from None
    finally:
        storage.release()
    K = matrices["K1"]
    if K.shape != (3, 3):
        raise DatasetError(path, "K1", f"must be 3x3, got {K.shape}")
    T = matrices["T"].ravel()
    if T.size != 3:
        raise DatasetError(path, "T", f"must have 3 entries, got {T.size}")
    return Intrinsics(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])), float(np.linalg.norm(T))


def _science(reader: _Reader, image_size: tuple[int, int]) -> tuple[ScienceEntry, ...]:
    entries = reader.table.get("science", [])
    if not isinstance(entries, list) or any(not isinstance(e, dict) for e in entries):
        raise reader.error("[[science]]", "must be an array of tables ([[science]] entries)")
    width, height = image_size
    result = []
    for index, entry in enumerate(entries):
        prefix = f"science[{index}]"
        pixel = reader.get(entry, prefix, "pixel", required=True)
        if (not isinstance(pixel, list) or len(pixel) != 2
                or any(_finite(v) is None for v in pixel)):
            raise reader.error(f"{prefix}.pixel", f"must be [u, v], two finite numbers, got {pixel!r}")
        u, v = (int(round(float(c))) for c in pixel)
        if not (0 <= u < width and 0 <= v < height):
            raise reader.error(f"{prefix}.pixel", f"({u}, {v}) lies outside the {width}x{height} image")
        if "sv" not in entry and any(k in entry for k in DESCRIPTORS):
            result.append(ScienceEntry(pixel=(u, v), sv=None, descriptors=_descriptors(reader, entry, prefix)))
            continue
        sv = _sv(reader, entry, prefix)
        if any(k in entry for k in DESCRIPTORS):
            raise reader.error(prefix, f"gives sv and descriptors ({', '.join(DESCRIPTORS)}): give one or the other")
        result.append(ScienceEntry(pixel=(u, v), sv=sv))
    return tuple(result)


DESCRIPTORS = ("structure", "texture", "composition")


def _descriptors(reader: _Reader, entry: dict, prefix: str) -> tuple[tuple[str, float | str], ...]:
    """A [[science]] entry's structure, texture, composition: each a score 0..10 or a label (a word the SV rule
    file defines; checked against it when the run starts)."""
    out = []
    for key in DESCRIPTORS:
        value = reader.get(entry, prefix, key, required=True)
        if isinstance(value, str):
            if not value.strip():
                raise reader.error(f"{prefix}.{key}", "is an empty label")
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 10:
            raise reader.error(f"{prefix}.{key}", f"must be a score 0..10 or a label, got {value!r}")
        out.append((key, value if isinstance(value, str) else float(value)))
    return tuple(out)


def _sv(reader: _Reader, entry: dict, prefix: str) -> float:
    value = reader.get(entry, prefix, "sv", required=True)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise reader.error(f"{prefix}.sv", f"must be a number, got {value!r}")
    if isinstance(value, float) and math.isnan(value):
        raise reader.error(f"{prefix}.sv", "is NaN")
    low, high = SV_RANGE
    if not low <= value <= high:
        raise reader.error(f"{prefix}.sv", f"must lie in {low:g}..{high:g}, got {value!r}")
    return float(value)


def _arm(reader: _Reader) -> ArmConfig | None:
    arm = reader.section("arm", required=False)
    if arm is None:
        return None
    reach = reader.number(arm, "arm", "reach_m", positive=True)
    T_camera = reader.transform(arm, "arm", "T_arm_from_camera", required=True)
    T_world = reader.transform(arm, "arm", "T_arm_from_world", required=False)
    ground_z = reader.number(arm, "arm", "ground_z_m", required=False)
    model = reader.string(arm, "arm", "model", required=False)
    if model is not None and not re.fullmatch(r"[A-Za-z0-9_-]{1,64}", model):
        raise reader.error("arm.model", f"must be an arm model's name (letters, digits, '_', '-'), got {model!r}")
    return ArmConfig(reach_m=reach, T_arm_from_camera=T_camera, T_arm_from_world=T_world, ground_z_m=ground_z,
                     model=model)


def _instrument(reader: _Reader) -> InstrumentConfig:
    """[instrument] (optional): contact_diameter_m, max_tilt_deg, max_roughness_mm, each positive."""
    section = reader.section("instrument", required=False)
    default = InstrumentConfig()
    values = {key: reader.number(section, "instrument", key, required=False, default=getattr(default, key),
                                 positive=True)
              for key in ("contact_diameter_m", "max_tilt_deg", "max_roughness_mm")}
    if values["max_tilt_deg"] >= 90.0:
        raise reader.error("instrument.max_tilt_deg", f"must be below 90, got {values['max_tilt_deg']!r}")
    return InstrumentConfig(**values)


def _truth_rocks(path: Path, image_size: tuple[int, int]) -> tuple[TruthRock, ...]:
    document = read_document(path, "JSON")
    rocks = document.get("rocks") if isinstance(document, dict) else None
    if not isinstance(rocks, list):
        raise DatasetError(path, "rocks", "missing, or not a list")
    width, height = image_size
    result = []
    for index, rock in enumerate(rocks):
        prefix = f"rocks[{index}]"
        if not isinstance(rock, dict):
            raise DatasetError(path, prefix, "must be an object")
        missing = [k for k in TRUTH_ROCK_KEYS if k not in rock]
        if missing:
            raise DatasetError(path, f"{prefix}.{missing[0]}", "missing key")

        def number(key: str) -> float:
            value = rock[key]
            if _finite(value) is None:
                raise DatasetError(path, f"{prefix}.{key}", f"must be a finite number, got {value!r}")
            return float(value)

        def vector(key: str, size: int) -> np.ndarray:
            value = rock[key]
            if (not isinstance(value, list) or len(value) != size
                    or any(_finite(v) is None for v in value)):
                raise DatasetError(path, f"{prefix}.{key}", f"must be a list of {size} numbers, got {value!r}")
            return np.asarray(value, dtype=np.float64)

        pixel = vector("pixel", 2)
        u, v = int(round(pixel[0])), int(round(pixel[1]))
        if not (0 <= u < width and 0 <= v < height):
            raise DatasetError(path, f"{prefix}.pixel", f"({u}, {v}) lies outside the {width}x{height} image")
        sv = number("sv")
        if not SV_RANGE[0] <= sv <= SV_RANGE[1]:
            raise DatasetError(path, f"{prefix}.sv", f"must lie in 0..9999, got {sv!r}")
        result.append(TruthRock(
            id=int(number("id")), pixel=(u, v), centroid_arm_m=vector("centroid_arm_m", 3),
            length_m=number("length_m"), width_m=number("width_m"), height_m=number("height_m"),
            footprint_area_m2=number("footprint_area_m2"), sv=sv,
            visible_pixels=int(rock.get("visible_pixels", 0)) if isinstance(rock.get("visible_pixels", 0), int) else 0,
            buried_fraction=number("buried_fraction_of_volume") if "buried_fraction_of_volume" in rock else None,
        ))
    return tuple(result)


def _optional_beside(reader: _Reader, section: dict | None, key: str, default_name: str) -> Path | None:
    """A file named in [truth] (must exist), else the conventional file name beside dataset.toml if present."""
    if section is not None and key in section:
        return reader.file(section, "truth", key)
    candidate = reader.path.parent / default_name
    return reader.inside(default_name, f"truth.{key}") if candidate.is_file() else None


def _images(reader: _Reader, camera: dict) -> tuple[Path, ...]:
    value = reader.get(camera, "camera", "images", required=True)
    root = reader.path.parent
    if isinstance(value, list):
        if not value or any(not isinstance(v, str) for v in value):
            raise reader.error("camera.images", "must be a folder, a glob pattern or a non-empty list of file names")
        paths = [reader.inside(v, "camera.images") for v in value]
    elif isinstance(value, str) and value:
        plain = list(itertools.takewhile(lambda part: not any(c in part for c in "*?["), Path(value).parts))
        reader.inside(Path(*plain) if plain else ".", "camera.images")  # the folder it lists must lie inside
        target = root / value
        try:
            found = target.iterdir() if target.is_dir() else map(Path, glob.glob(str(target)))
            found = [p for p in found if p.suffix.lower() in IMAGE_SUFFIXES]
        except (OSError, ValueError) as error:
            raise reader.error("camera.images", f"{value!r} cannot be listed ({error})") from None
        paths = sorted(reader.check_inside(p, "camera.images") for p in found)
    else:
        raise reader.error("camera.images", "must be a folder, a glob pattern or a list of file names")
    if len(paths) < 2:
        raise reader.error("camera.images", f"needs at least 2 images, found {len(paths)} from {value!r}")
    for path in paths:
        if not path.is_file():
            raise DatasetError(path, "camera.images", "image file not found")
    return tuple(paths)


def load(path: str | Path, *, max_megapixels: float = MAX_MEGAPIXELS) -> Dataset:
    """Read a dataset folder (or its dataset.toml) into a checked `Dataset`; DatasetError on any problem.

    Every file it names must lie in its folder, and every image is sized from its header (at most
    `max_megapixels`, at least MIN_SIDE_PX a side) before any pixel is decoded.
    """
    path = Path(path)
    toml_path = path / "dataset.toml" if path.is_dir() else path
    if not toml_path.is_file():
        raise DatasetError(toml_path, None, "no dataset.toml here")
    root = toml_path.parent.resolve()
    if not toml_path.resolve().is_relative_to(root):
        raise DatasetError(toml_path, None, f"resolves to {toml_path.resolve()}, outside the dataset folder {root}")
    toml_path = toml_path.resolve()
    reader = _Reader(toml_path, _read_toml(toml_path), root)
    name = reader.string(reader.table, "", "name", required=False, default=root.name)
    problem = name_problem(name)
    if problem:
        raise reader.error("name", problem if "name" in reader.table else f"{problem} (the folder's name: no name key)")
    kind = reader.string(reader.table, "", "kind", required=True)
    if kind not in KINDS:
        raise reader.error("kind", f"unknown kind {kind!r} (expected one of {', '.join(KINDS)})")
    camera = reader.section("camera", required=True)
    truth_section = reader.section("truth", required=False)
    extra = {k: v for k, v in reader.table.items()
             if k not in ("name", "kind", "camera", "stereo", "arm", "science", "instrument")}

    fields: dict[str, Any] = {}
    if kind == "stereo":
        left = reader.file(camera, "camera", "left")
        right = reader.file(camera, "camera", "right")
        left_size = checked_image_size(left, "camera.left", max_megapixels)
        right_size = checked_image_size(right, "camera.right", max_megapixels)
        if left_size != right_size:
            raise reader.error("camera.right", f"image size {right_size[0]}x{right_size[1]} differs from the left "
                                               f"image's {left_size[0]}x{left_size[1]}")
        calibration = reader.file(camera, "camera", "calibration", required=False)
        rectified = reader.boolean(camera, "camera", "rectified", default=calibration is None)
        intrinsics = _intrinsics(reader, camera, required=calibration is None)
        baseline = reader.number(camera, "camera", "baseline_m", required=calibration is None, positive=True)
        if calibration is not None:
            calibrated, calibrated_baseline = _calibration_intrinsics(calibration)
            intrinsics = intrinsics or calibrated
            baseline = baseline if baseline is not None else calibrated_baseline
        stereo = reader.section("stereo", required=False)
        num_disparities = reader.integer(stereo, "stereo", "num_disparities")
        if num_disparities is not None and (num_disparities <= 0 or num_disparities % 16):
            raise reader.error("stereo.num_disparities", f"must be a positive multiple of 16, got {num_disparities}")
        # The search is padded by its range: a range wider than the image allocates memory, never finds a match.
        width = left_size[0]
        if num_disparities is not None and num_disparities > -(-width // 16) * 16:
            raise reader.error("stereo.num_disparities", f"must be at most the image width ({width} px) rounded up "
                                                         f"to 16, got {num_disparities}")
        image_size = left_size
        doffs = reader.number(camera, "camera", "doffs", required=False, default=0.0)
        min_disparity = reader.integer(stereo, "stereo", "min_disparity")
        if min_disparity is not None and abs(min_disparity) >= width:
            raise reader.error("stereo.min_disparity", f"must lie within the image width ({width} px) of 0, "
                                                       f"got {min_disparity}")
        fields.update(
            left=left, right=right, baseline_m=baseline, doffs=doffs, rectified=rectified, calibration=calibration,
            min_disparity=min_disparity, num_disparities=num_disparities,
        )
    elif kind == "pds":   # the pair's camera models are in its products' labels: datasets/pds_dataset.py
        from datasets.pds_dataset import pds_fields

        arm_table, pds_arm = reader.section("arm", required=False), None
        if arm_table is not None:
            pds_arm = (reader.number(arm_table, "arm", "reach_m", positive=True),
                       reader.transform(arm_table, "arm", "T_arm_from_rover", required=True))
        fields.update(pds_fields(toml_path, reader.file(camera, "camera", "left"),
                                 reader.file(camera, "camera", "right", required=False), pds_arm,
                                 max_megapixels=max_megapixels))
        intrinsics, image_size = None, fields.pop("image_size")
    else:
        images = _images(reader, camera)
        reference = reader.file(camera, "camera", "reference_image", required=False) or images[0]
        if reference not in images:
            raise reader.error("camera.reference_image", f"{reference.name} is not one of camera.images")
        baseline_image = reader.file(camera, "camera", "baseline_image", required=False)
        if baseline_image is not None and baseline_image not in images:
            raise reader.error("camera.baseline_image", f"{baseline_image.name} is not one of camera.images")
        if baseline_image is not None and baseline_image == reference:
            raise reader.error("camera.baseline_image", "must differ from camera.reference_image")
        baseline = reader.number(camera, "camera", "baseline_m", required=baseline_image is not None, positive=True)
        if baseline is not None and baseline_image is None:
            raise reader.error("camera.baseline_image", "missing key (camera.baseline_m needs it)")
        model = reader.file(camera, "camera", "model", required=False)
        if model is not None:
            _check_colmap_model(model, reader)
        intrinsics = _intrinsics(reader, camera, required=False)
        for image in images:
            check_image_header(image, "camera.images", max_megapixels)
        image_size = checked_image_size(reference, "camera.reference_image", max_megapixels)
        fields.update(images=images, reference_image=reference, baseline_image=baseline_image,
                      baseline_m=baseline, model=model)

    truth_file = _optional_beside(reader, truth_section, "rocks", "truth.json")
    bounding_box = None
    if truth_section is not None and "bounding_box_world_m" in truth_section:
        box = truth_section["bounding_box_world_m"]
        try:
            bounding_box = np.asarray(box, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            bounding_box = None
        if bounding_box is None or bounding_box.shape != (2, 3) or not np.isfinite(bounding_box).all():
            raise reader.error("truth.bounding_box_world_m", "must be [[xmin, ymin, zmin], [xmax, ymax, zmax]]")
    arm = fields.pop("arm") if kind == "pds" else _arm(reader)
    if kind == "colmap" and fields["model"] is None and arm is not None and fields["baseline_m"] is None \
            and arm.ground_z_m is None:   # SfM alone has no scale, and the arm frame's distances need one
        raise reader.error("camera.baseline_m", "missing key: a multi-view set without camera.model needs a metric "
                                                "scale for its [arm] distances: camera.baseline_image and "
                                                "camera.baseline_m, or arm.ground_z_m")
    self_mask = reader.file(camera, "camera", "self_mask", required=False)
    if self_mask is not None:
        mask_size = checked_image_size(self_mask, "camera.self_mask", max_megapixels)
        if mask_size != tuple(image_size):
            raise reader.error("camera.self_mask", f"image size {mask_size[0]}x{mask_size[1]} differs from the "
                                                   f"left / reference image's {image_size[0]}x{image_size[1]}")
    truth_images = {}
    for field, key, default in (("labels", "labels", "labels.png"), ("disparity_true", "disparity", "disparity_true.pfm"),
                                ("mask_nonoccluded", "mask_nonoccluded", "mask_nonoccluded.png")):
        truth_images[field] = _optional_beside(reader, truth_section, key, default)
        if truth_images[field] is not None:  # the pipeline and the benchmarks decode them
            check_image_header(truth_images[field], f"truth.{key}", max_megapixels)
    return Dataset(
        name=name, kind=kind, root=root, intrinsics=intrinsics, image_size=image_size,
        arm=arm, instrument=_instrument(reader), science=_science(reader, image_size),
        truth=_truth_rocks(truth_file, image_size) if truth_file is not None else None, truth_file=truth_file,
        **truth_images, bounding_box_world_m=bounding_box, extra=extra, self_mask=self_mask, **fields,
    )


def _check_colmap_model(model: Path, reader: _Reader) -> None:
    if not model.is_dir():
        raise DatasetError(model, "camera.model", "must be a folder holding a COLMAP model")
    for stem in ("cameras", "images", "points3D"):
        if not ((model / f"{stem}.txt").is_file() or (model / f"{stem}.bin").is_file()):
            raise DatasetError(model / f"{stem}.txt", "camera.model", f"COLMAP model lacks {stem}.txt / {stem}.bin")
    for entry in model.rglob("*"):  # pycolmap and the fingerprint read them all
        reader.check_inside(entry, "camera.model")


def discover(root: str | Path) -> list[Path]:
    """Every folder under `root` (itself included) that holds a dataset.toml, sorted."""
    root = Path(root)
    return sorted(p.parent for p in root.rglob("dataset.toml") if not any(part.startswith(".") for part in
                                                                           p.relative_to(root).parts))
