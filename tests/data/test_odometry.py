"""Odometry simulated from ego poses (holo.data.odometry)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from holo.data.frames import Frame
from holo.data.odometry import simulated_odometry
from holo.errors import InputError
from holo.geometry import SE2


def _drive(scene: str, n: int, step_m: float = 5.0, turn: float = 0.02) -> list[Frame]:
    poses, pose = [], SE2(torch.tensor([100.0, -50.0, 0.4], dtype=torch.float64))
    for _ in range(n):
        poses.append(tuple(float(x) for x in pose.data))
        pose = pose.compose(SE2(torch.tensor([step_m, 0.0, turn], dtype=torch.float64)))
    return [Frame(f"{scene}-{i}", scene, "city", (), p) for i, p in enumerate(poses)]


def _increments(poses: list) -> np.ndarray:
    return np.array(
        [
            SE2(torch.tensor(b)).relative_to(SE2(torch.tensor(a))).data.numpy()
            for a, b in itertools.pairwise(poses)
        ]
    )


def test_without_noise_the_motion_is_the_ego_poses():
    frames = _drive("a", 6) + _drive("b", 4)
    odo = simulated_odometry(frames)
    for scene in ("a", "b"):
        mine = [f for f in frames if f.scene == scene]
        assert odo[mine[0].token] == pytest.approx(mine[0].ego_pose)
        got = _increments([odo[f.token] for f in mine])
        assert np.allclose(got, _increments([f.ego_pose for f in mine]), atol=1e-9)


def test_noise_accumulates_at_the_stated_size_and_is_repeatable():
    frames = _drive("long", 2001)
    odo = simulated_odometry(frames, noise_pct=2.0, noise_deg=0.5)
    assert odo == simulated_odometry(frames, noise_pct=2.0, noise_deg=0.5)
    err = _increments([odo[f.token] for f in frames]) - _increments([f.ego_pose for f in frames])
    # Per step: 2 % of 5 m per axis and 0.5° of yaw (standard deviations, 2,000 draws each).
    assert err[:, :2].std() == pytest.approx(0.1, rel=0.1)
    assert np.degrees(err[:, 2]).std() == pytest.approx(0.5, rel=0.1)
    assert abs(err.mean(0)).max() < 0.02
    other = simulated_odometry(frames, noise_pct=2.0, noise_deg=0.5, seed=1)
    assert other[frames[-1].token] != odo[frames[-1].token]
    # Drift: the yaw error's random walk leaves the end of a 10 km drive far from the truth.
    assert math.dist(odo[frames[-1].token][:2], frames[-1].ego_pose[:2]) > 5.0


def test_scale_and_heading_drift_are_one_draw_per_drive():
    frames = [f for s in "abcdefgh" for f in _drive(s, 5)]
    white = simulated_odometry(frames, noise_pct=1.0, noise_deg=0.2)
    odo = simulated_odometry(frames, scale_pct=3.0, drift_deg_per_100m=2.0)
    noisy = simulated_odometry(frames, noise_pct=1.0, noise_deg=0.2, scale_pct=3.0, drift_deg_per_100m=2.0)
    scales, drifts = [], []
    for scene in "abcdefgh":
        mine = [f for f in frames if f.scene == scene]
        got, true = _increments([odo[f.token] for f in mine]), _increments([f.ego_pose for f in mine])
        # Every increment of a drive is scaled alike and turned by the same degrees per metre.
        ratio = np.hypot(got[:, 0], got[:, 1]) / np.hypot(true[:, 0], true[:, 1])
        assert np.allclose(ratio, ratio[0], atol=1e-5)
        assert np.allclose(got[:, :2], ratio[0] * true[:, :2], atol=1e-4)
        per_m = np.degrees(got[:, 2] - true[:, 2]) / np.hypot(true[:, 0], true[:, 1])
        assert np.allclose(per_m, per_m[0], atol=1e-4)
        scales.append(ratio[0] - 1)
        drifts.append(per_m[0] * 100)
        # The white noise is drawn as without the systematic errors: it adds on top of them.
        both = _increments([noisy[f.token] for f in mine]) - got
        alone = _increments([white[f.token] for f in mine]) - true
        assert np.allclose(both, alone, atol=1e-4) and abs(alone).max() > 0.01
    assert len(set(np.round(scales, 4))) == 8 and len(set(np.round(drifts, 3))) == 8
    # N(0, 3 %) and N(0, 2°/100 m) over 8 drives: nonzero, and of that size.
    assert 0.3 < np.std(scales) * 100 < 6.0 and 0.2 < np.std(drifts) < 4.0


def test_negative_noise_is_refused():
    with pytest.raises(InputError, match="odometry noise"):
        simulated_odometry(_drive("a", 3), noise_pct=-1.0)
    with pytest.raises(InputError, match="drift_deg_per_100m"):
        simulated_odometry(_drive("a", 3), drift_deg_per_100m=-1.0)
