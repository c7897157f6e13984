"""The typed form of a dataset (what `datasets.load` returns). Frames and units: datasets/README.md."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from datasets.camera_models import CameraModel

MAX_MEGAPIXELS = 40.0
"""Default limit on an image's size, million pixels (samples over all bands for a PDS product): `load`'s and
`read_product`'s `max_megapixels`, and `--max-megapixels` of `run` and `reconstruct`."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels, OpenCV convention (pixel centres at integer coordinates)."""

    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class ArmConfig:
    """The arm: its reach and where it sits relative to the cameras."""

    reach_m: float
    T_arm_from_camera: np.ndarray
    """4x4 rigid transform, p_arm = T @ p_camera (homogeneous, metres), of the left / reference camera."""
    T_arm_from_world: np.ndarray | None = None
    """4x4, for a multi-view model with known world poses."""
    ground_z_m: float | None = None
    """The support surface's z in the arm frame (metres; negative: below the shoulder), as a rover knows it from
    its wheels' contact plane; None when not given. The ground model looks for a level surface at this height
    before it falls back to the largest level plane in view."""
    model: str | None = None
    """[arm] model: the name of an arm model the pipeline ships (pipeline/measurement/arms/<name>.toml) for the
    placement check; None: the pipeline picks one by reach. Read here as a plain name, looked up there."""


@dataclass(frozen=True)
class InstrumentConfig:
    """The contact instrument ([instrument] of dataset.toml): its plate's diameter and what it tolerates."""

    contact_diameter_m: float = 0.045
    max_tilt_deg: float = 20.0
    """Largest angle of the contact patch's normal from the local vertical."""
    max_roughness_mm: float = 5.0
    """Largest RMS distance of the patch's points from its plane."""

    def within(self, tilt_deg: float, roughness_mm: float) -> bool:
        """tilt_deg (degrees) and RMS roughness_mm (mm) both within the limits."""
        return tilt_deg <= self.max_tilt_deg and roughness_mm <= self.max_roughness_mm


@dataclass(frozen=True)
class ScienceEntry:
    pixel: tuple[int, int]
    """(u, v) in the dataset's left / reference image, on the rock."""
    sv: float | None
    """Science value score, 0..9999 (KSTIS); None when the entry gives descriptors instead."""
    descriptors: tuple[tuple[str, float | str], ...] | None = None
    """(structure, texture, composition) as (name, score 0..10 or a label) pairs, for an SV rule file to turn
    into the SV (fuzzy/kstis.py; `touchability run --sv-rules`); None when the entry gives sv."""
    source: str = "sv"
    """Where sv came from: "sv" ([[science]] sv), "descriptors" (an SV rule file), "sv table" (--sv-table)."""


@dataclass(frozen=True)
class TruthRock:
    """Ground truth of one rendered rock (truth.json)."""

    id: int
    pixel: tuple[int, int]
    centroid_arm_m: np.ndarray
    length_m: float
    width_m: float
    height_m: float
    footprint_area_m2: float
    sv: float
    visible_pixels: int = 0
    """How many pixels of the left / reference image show this rock (0 when unknown)."""
    buried_fraction: float | None = None
    """The fraction of the rock's volume under the ground (truth.json `buried_fraction_of_volume`; None when
    the file does not give it)."""


@dataclass(frozen=True)
class PdsPair:
    """kind 'pds': the two camera models (datasets.camera_models) and the arm's pose in their rover frame."""

    left_model: CameraModel
    right_model: CameraModel
    frame: str
    """The rover frame both models are in (e.g. ROVER_NAV_FRAME): x forward, y right, z down."""
    T_arm_from_rover: np.ndarray | None
    """4x4, p_arm = T p_rover; None when neither [arm] nor a mission default gives it."""
    arm_approximate: bool
    """True when the arm's pose is a shipped mission default, not the dataset's [arm] section."""
    arm_source: str
    mission: str


@dataclass(frozen=True)
class Dataset:
    """One dataset folder: a stereo pair (kind 'stereo'), a multi-view set ('colmap') or a PDS pair ('pds')."""

    name: str
    kind: Literal["stereo", "colmap", "pds"]
    root: Path
    """The folder holding dataset.toml."""
    intrinsics: Intrinsics | None
    image_size: tuple[int, int]
    """(width, height) of the left / reference image."""
    # stereo
    left: Path | None = None
    right: Path | None = None
    baseline_m: float | None = None
    doffs: float = 0.0
    rectified: bool = True
    """False: a raw pair, rectified from feature matches, results approximate."""
    calibration: Path | None = None
    """OpenCV FileStorage with K1 D1 K2 D2 R T: the pipeline rectifies."""
    min_disparity: int | None = None
    num_disparities: int | None = None
    # colmap
    images: tuple[Path, ...] = ()
    reference_image: Path | None = None
    baseline_image: Path | None = None
    model: Path | None = None
    self_mask: Path | None = None
    """[camera] self_mask: an image the size of the left / reference image, non-zero where the rover's own
    hardware (wheels, deck, the arm in its known pose) is in view; those pixels are never a rock."""
    # both
    arm: ArmConfig | None = None
    """None: reconstruct and segment, score nothing."""
    instrument: InstrumentConfig = field(default_factory=InstrumentConfig)
    """[instrument] (defaults when the section is absent)."""
    science: tuple[ScienceEntry, ...] = ()
    truth: tuple[TruthRock, ...] | None = None
    labels: Path | None = None
    """Rendered scenes: labels.png, uint16 rock id per pixel (0 = not a rock)."""
    disparity_true: Path | None = None
    """Rendered scenes: disparity_true.pfm; Middlebury: disp0GT.pfm."""
    mask_nonoccluded: Path | None = None
    """Middlebury: mask0nocc.png."""
    truth_file: Path | None = None
    """The truth.json the `truth` rocks were read from."""
    bounding_box_world_m: np.ndarray | None = None
    """(2, 3) [min corner, max corner] of the scene's object in the model's world frame (templeRing)."""
    extra: dict = field(default_factory=dict)
    """Optional fields a dataset.toml may add (kept as read)."""
    pds: PdsPair | None = None
    """kind 'pds': the two products' camera models and the arm's pose in their rover frame."""

    @property
    def toml_path(self) -> Path:
        return self.root / "dataset.toml"

    def input_files(self) -> list[Path]:
        files = [self.toml_path, self.left, self.right, self.calibration, self.self_mask, *self.images]
        return [Path(f) for f in files if f is not None and Path(f).is_file()]

    def fingerprint(self) -> str:
        """sha256 over dataset.toml and every input file: unchanged inputs give the same value."""
        digest = hashlib.sha256()
        files = self.input_files()
        if self.model is not None and Path(self.model).is_dir():
            files += sorted(p for p in Path(self.model).rglob("*") if p.is_file())
        for path in files:
            digest.update(str(path.relative_to(self.root) if path.is_relative_to(self.root) else path).encode())
            digest.update(path.read_bytes())
        return digest.hexdigest()
