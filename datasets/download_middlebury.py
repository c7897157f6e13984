"""Download the full Middlebury 2014 stereo set (23 scenes with ground truth) and write a dataset.toml for each.

    python -m datasets.download_middlebury --out datasets/middlebury2014_full [--scenes Adirondack Piano ...]
    (or `make datasets-full`)

Source: https://vision.middlebury.edu/stereo/data/scenes2014/ (D. Scharstein et al., "High-resolution stereo
datasets with subpixel-accurate ground truth", GCPR 2014; cite it when you use the data). Each scene's
"-perfect" version (perfectly rectified): im0.png, im1.png, calib.txt, disp0.pfm (full resolution, about
3000 x 2000 px, some 40 MB a scene). Needs internet; nothing in the tests does. Files already downloaded are kept.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
import urllib.error
import urllib.request
from pathlib import Path

BASE_URL = "https://vision.middlebury.edu/stereo/data/scenes2014/datasets"
SCENES = (
    "Adirondack", "Backpack", "Bicycle1", "Cable", "Classroom1", "Couch", "Flowers", "Jadeplant", "Mask",
    "Motorcycle", "Piano", "Pipes", "Playroom", "Playtable", "Recycle", "Shelves", "Shopvac", "Sticks",
    "Storage", "Sword1", "Sword2", "Umbrella", "Vintage",
)
FILES = ("calib.txt", "im0.png", "im1.png", "disp0.pfm")


def parse_calib(text: str) -> dict:
    """Middlebury calib.txt -> {'cam0': 3x3 list, 'cam1': ..., 'doffs', 'baseline' (mm), 'ndisp', ...}."""
    values: dict = {}
    for name in ("cam0", "cam1"):
        match = re.search(name + r"\s*=\s*\[([^\]]*)\]", text)
        if match is None:
            raise ValueError(f"calib.txt has no {name}")
        numbers = [float(v) for v in match.group(1).replace(";", " ").split()]
        values[name] = [numbers[0:3], numbers[3:6], numbers[6:9]]
    for key, value in re.findall(r"^\s*(\w+)\s*=\s*([-+0-9.eE]+)\s*$", text, flags=re.MULTILINE):
        if not key.startswith("cam"):
            values[key] = float(value)
    return values


def dataset_toml(scene: str, calib: dict) -> str:
    K = calib["cam0"]
    ndisp = int(calib.get("ndisp", 256))
    return f"""# Middlebury 2014 "{scene}" (perfect rectification, full resolution), from {BASE_URL}/{scene}-perfect/
# Values from calib.txt: cam0 gives fx, cx, cy; baseline {calib['baseline']:g} mm -> metres; doffs = cx1 - cx0.
# Cite: Scharstein et al., GCPR 2014. No [arm]: an indoor scene.
name = "middlebury2014-{scene}"
kind = "stereo"

[camera]
left = "im0.png"
right = "im1.png"
fx = {K[0][0]!r}
fy = {K[1][1]!r}
cx = {K[0][2]!r}
cy = {K[1][2]!r}
baseline_m = {round(calib['baseline'] / 1000.0, 9)!r}
doffs = {calib.get('doffs', 0.0)!r}

[stereo]
min_disparity = 0
num_disparities = {int(math.ceil(ndisp / 16) * 16)}   # calib.txt ndisp = {ndisp}

[truth]
disparity = "disp0.pfm"
"""


def _fetch(url: str, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".part")
    try:
        with os.fdopen(handle, "wb") as out, urllib.request.urlopen(url, timeout=60) as response:
            while chunk := response.read(1 << 20):
                out.write(chunk)
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def download(out: Path, scenes: list[str], progress=print) -> list[Path]:
    folders = []
    for index, scene in enumerate(scenes, start=1):
        folder = out / scene
        for name in FILES:
            target = folder / name
            if target.is_file() and target.stat().st_size > 0:
                continue
            progress(f"[{index}/{len(scenes)}] {scene}/{name}")
            _fetch(f"{BASE_URL}/{scene}-perfect/{name}", target)
        (folder / "dataset.toml").write_text(dataset_toml(scene, parse_calib((folder / "calib.txt").read_text())))
        folders.append(folder)
    (out / "README.txt").write_text(
        f"Middlebury 2014 stereo datasets, downloaded by datasets/download_middlebury.py from {BASE_URL}/\n"
        "D. Scharstein, H. Hirschmueller, Y. Kitajima, G. Krathwohl, N. Nesic, X. Wang, P. Westling:\n"
        "High-resolution stereo datasets with subpixel-accurate ground truth. GCPR 2014.\n"
        "Licence: none stated by Middlebury; cite the paper above.\n")
    return folders


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m datasets.download_middlebury", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("datasets/middlebury2014_full"), help="target folder")
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), metavar="SCENE",
                        help=f"which scenes (default: all {len(SCENES)})")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.scenes) - set(SCENES))
    if unknown:
        parser.error(f"unknown scene(s) {', '.join(unknown)}; known: {', '.join(SCENES)}")
    try:
        folders = download(args.out, args.scenes)
    except (urllib.error.URLError, TimeoutError, ConnectionError) as error:
        reason = getattr(error, "reason", error)
        print(f"download_middlebury: error: cannot download from {BASE_URL} ({reason}).\n"
              "This needs internet access; nothing else in touchability does (the quarter-size scenes in "
              "datasets/middlebury2014_Q ship with the repository). Files already fetched are kept; run again "
              "to resume.", file=sys.stderr)
        return 1
    print(f"wrote {len(folders)} datasets under {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
