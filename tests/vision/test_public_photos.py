"""``vsdrake detect`` on real photos: the AprilTag project's public test photos (tag36h11,
NASA Swarmathon; ``tests/data/apriltag_public/README.md``) against the reference
implementation's own detections of them (47 tags in 3 photos).

The references are in AprilTag's corner order and pixel convention; ours are top-left first
as printed, in OpenCV's convention. Each reference is matched to the detection of its id whose
corners, in the same order, are nearest: a wrong order or a wrong half-pixel shows up as
corner errors of a tag's size or of 0.7 px.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from vsdrake.app.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "apriltag_public"
PHOTOS = sorted(DATA.glob("*.jpg"))
#: A detection further than this from a reference (mean over its corners) is another tag [px].
SAME_TAG_PX = 3.0


def reference(photo: Path) -> list[tuple[int, np.ndarray]]:
    """``(id, corners (4, 2))`` of each reference detection, in our order and convention."""
    refs = []
    for line in photo.with_suffix(".txt").read_text().splitlines():
        numbers = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", line)]
        if numbers:
            corners = np.array(numbers[1:]).reshape(4, 2)
            refs.append((int(numbers[0]), corners[::-1] - 0.5))
    return refs


def corner_errors(detections: list[dict], refs) -> tuple[int, list[float]]:
    """How many references were found, and the corner errors of those found [px]."""
    found, errors = 0, []
    for tag_id, ref in refs:
        candidates = [np.linalg.norm(np.array(d["corners"]) - ref, axis=1)
                      for d in detections if d["id"] == tag_id]
        best = min(candidates, key=np.mean, default=None)
        if best is not None and best.mean() < SAME_TAG_PX:
            found += 1
            errors.extend(best.tolist())
    return found, errors


def detect(tmp_path: Path, *options: str) -> tuple[int, int, np.ndarray]:
    out = tmp_path / "detections.json"
    assert main(["detect", *map(str, PHOTOS), "--family", "tag36h11", *options,
                 "--out", str(out)]) == 0
    images = json.loads(out.read_text())["images"]
    assert [Path(im["file"]).name for im in images] == [p.name for p in PHOTOS]
    found = total = 0
    errors: list[float] = []
    for photo, image in zip(PHOTOS, images, strict=True):
        refs = reference(photo)
        n, e = corner_errors(image["detections"], refs)
        found, total, errors = found + n, total + len(refs), errors + e
    return found, total, np.array(errors)


def test_the_public_photos_are_here():
    assert len(PHOTOS) == 3
    assert sum(len(reference(p)) for p in PHOTOS) == 47


def test_detect_finds_the_reference_tags_with_default_settings(tmp_path):
    """The issue's target: at least 44 of the 47 found, corners within a median of 0.5 px
    (edge refinement on, as by default, moves the corners off the reference's, which has it
    off)."""
    found, total, errors = detect(tmp_path)
    assert total == 47
    assert found >= 44
    assert np.median(errors) <= 0.5


def test_detect_reproduces_the_reference_with_its_settings(tmp_path):
    """With the reference's own settings (decimate 1, no edge refinement) the corners are the
    reference's: the order and the half-pixel convention are right."""
    found, total, errors = detect(tmp_path, "--decimate", "1", "--no-refine-edges")
    assert found >= 46
    assert np.median(errors) <= 0.05
    assert np.percentile(errors, 95) <= 0.25

