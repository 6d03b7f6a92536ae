"""The examples under examples/ run as a user runs them and print what they say they print."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from holo.data.datamodule import build_dataset
from holo_testing import synth_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.slow
def test_localize_keyframe_prints_the_pose_its_error_and_confidence(synth_root):
    run = subprocess.run(
        [sys.executable, str(EXAMPLES / "localize_keyframe.py"), str(synth_root), "--sample", "0"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    rows = {
        m["name"]: [float(v) for v in m.groups()[1:]]
        for m in re.finditer(r"^(?P<name>\w+)\s+x (\S+) m, y (\S+) m, yaw (\S+) deg$", run.stdout, re.M)
    }
    assert set(rows) == {"prior", "estimate", "truth"}
    # The truth the example read with the devkit is holo's own reading of that keyframe.
    ds = build_dataset(synth_config(synth_root), "all", train=False)
    first = next(f for f in ds.frames if f.token == ds.adapter.nusc.sample[0]["token"])
    x, y, yaw = first.ego_pose
    assert rows["truth"] == pytest.approx([x, y, math.degrees(yaw)], abs=0.01)
    # The prior is the truth moved 12 m ahead and 8 m to the right, and turned by 10 degrees.
    dx, dy = rows["prior"][0] - x, rows["prior"][1] - y
    assert dx * math.cos(yaw) + dy * math.sin(yaw) == pytest.approx(12.0, abs=0.01)
    assert -dx * math.sin(yaw) + dy * math.cos(yaw) == pytest.approx(-8.0, abs=0.01)
    err = re.search(r"^error\s+(\S+) m, (\S+) deg", run.stdout, re.M)
    conf = re.search(r"^confidence ([0-9.]+)", run.stdout, re.M)
    assert err and conf and math.isfinite(float(err[1])) and 0 <= float(conf[1]) <= 1
