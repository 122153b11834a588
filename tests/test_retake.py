"""Retakes through ``a2r animate --keep FILE --frames A-B --regions mouth``, on the demo's held-out shots.

The animator's delivered keys of each held-out pick-up are the work to keep; the line is animated
again by the trained tiny models, in a frame range and for the mouth only. Everything outside the
range and every other region must come back as it was, and the edges must join without a jump.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from a2r.cli import app
from a2r.curves import Clip
from a2r.formats import keys_json, read_curves
from a2r.rig import load_character

pytestmark = pytest.mark.integration


def held_out_shots(root: Path) -> list[Path]:
    return sorted(
        p.parent for p in (root / "data" / "shots" / "mira").glob("*/shot.yaml") if "holdout: true" in p.read_text()
    )


def animate(root: Path, shot: Path, *extra: str) -> Clip:
    result = CliRunner().invoke(
        app,
        ["animate", str(shot / "audio.wav"), "--character", "mira", "--root", str(root), "--format", "json", *extra],
    )
    assert result.exit_code == 0, result.output
    return keys_json.from_document(json.loads(result.stdout))


def curves_file(shot: Path) -> Path:
    return next(p for p in shot.iterdir() if p.stem == "curves")


def one_sided(curve, frame: float, side: int, eps: float = 1e-5) -> float:
    at, near = curve.sample(np.array([frame, frame + side * eps]))
    return float((near - at) / (side * eps))


@pytest.fixture(scope="module")
def project(animatable_project, tmp_path_factory) -> Path:
    root, uri = animatable_project
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MLFLOW_TRACKING_URI", uri)
        yield root


def test_a_retake_of_the_mouth_in_a_frame_range_keeps_every_other_key_on_every_held_out_shot(project):
    rig = load_character(project / "registry" / "mira.yaml")
    mouth = set(rig.region_controllers("mouth"))
    shots = held_out_shots(project)
    assert len(shots) >= 10
    for shot in shots:
        old = read_curves(curves_file(shot))
        start, end = old.frame_range
        first, last = float(round(start + 0.3 * (end - start))), float(round(start + 0.7 * (end - start))) + 0.5
        frames = f"{first:g}-{last:g}"
        fresh = animate(project, shot, "--start-frame", f"{start:g}", "--region", "mouth")
        spliced = animate(
            project, shot, "--start-frame", f"{start:g}", "--keep", str(curves_file(shot)), "--frames", frames,
            "--regions", "mouth",
        )  # fmt: skip
        assert set(spliced.curves) == set(old.curves) | set(fresh.curves), shot.name
        retaken = 0
        for name, before in old.curves.items():
            after = spliced.curves[name]
            if name not in mouth:  # another region: the curve comes back as it was, key for key
                assert keys_json.curve_to_json(after) == keys_json.curve_to_json(before), (shot.name, name)
                continue
            ours = keys_json.curve_to_json(after)["keys"]
            theirs = {k["frame"]: k for k in keys_json.curve_to_json(before)["keys"]}
            kept = {k["frame"]: k for k in ours}
            for frame, key in theirs.items():
                if first <= frame <= last:
                    continue
                got = kept[frame]  # every key outside the range is there, with its value and slopes
                assert (got["value"], got["in_slope"], got["out_slope"]) == (
                    key["value"], key["in_slope"], key["out_slope"],
                ), (shot.name, name, frame)  # fmt: skip
            outside = np.concatenate([np.arange(start - 3, first, 0.25), np.arange(last + 0.25, end + 3, 0.25)])
            scale = rig.controller(name).max - rig.controller(name).min
            np.testing.assert_allclose(after.sample(outside), before.sample(outside), atol=1e-9 * scale)
            for edge in (first, last):
                assert edge in kept, (shot.name, name, edge)
                assert after.sample(np.array([edge]))[0] == pytest.approx(
                    before.sample(np.array([edge]))[0], abs=1e-12 * scale
                )
                old_left, old_right = one_sided(before, edge, -1), one_sided(before, edge, 1)
                if abs(old_left - old_right) < 1e-6 * scale:  # the old curve was smooth there: so is the new one
                    assert one_sided(after, edge, -1) == pytest.approx(one_sided(after, edge, 1), abs=1e-3 * scale)
            # inside, the new take's own keys
            new_inner = [k for k in keys_json.curve_to_json(fresh.curves[name])["keys"] if first < k["frame"] < last]
            assert all(kept[k["frame"]]["value"] == k["value"] for k in new_inner), (shot.name, name)
            retaken += len(new_inner)
        assert retaken > 0, shot.name


def test_frames_without_the_keys_to_keep_and_a_backward_range_are_refused_in_one_line(project):
    shot = held_out_shots(project)[0]
    args = ["animate", str(shot / "audio.wav"), "--character", "mira", "--root", str(project)]
    result = CliRunner().invoke(app, [*args, "--frames", "10-20"])
    assert result.exit_code == 2 and "--keep FILE" in result.output
    result = CliRunner().invoke(app, [*args, "--keep", str(curves_file(shot)), "--frames", "20-10"])
    assert result.exit_code == 2 and "must end after it starts" in result.output
