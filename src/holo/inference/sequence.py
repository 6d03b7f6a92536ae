"""Sequential localization (holo's addition; the paper names temporal cues as its future work).

One keyframe cannot tell apart positions along a straight road; a drive can. The exhaustive search
scores every candidate pose of a keyframe (``PoseVolume``). For the present keyframe t, each of its
candidates is carried by the odometry to each of the last ``frames`` keyframes s of the same drive,
where the search's posterior of s is read (trilinear in shift and yaw), and the log-posteriors add:

    log P_t(c) + Σ_s max(log P_s(A_s ∘ c ∘ D_s), floor),   D_s = O_t⁻¹ ∘ O_s,   A_s = prior_s⁻¹ ∘ prior_t,

with c a candidate relative to the prior of t (forward, left, yaw in its heading-up tile), O the
odometry poses and P = softmax(score / temperature) over each keyframe's candidates. The floor keeps
one keyframe's confident mistake, or a candidate outside another keyframe's search, from vetoing a
pose the others support. With the past keyframes alone (``future=0``) the estimate is available
online; offline smoothing (``future=F``) also sums the drive's next F keyframes, the same way, so a
keyframe's estimate waits for them (``push`` / ``flush``).

Neighbouring keyframes see much of the same street, so their evidence is not independent: a sum of n
log-posteriors is as sharp as n independent keyframes would make it, and its spread too narrow. With
``correlation`` ρ (equicorrelated evidence) the sum is divided by 1 + ρ (n - 1), the number of
keyframes it is worth as a fraction of n: the estimate is unchanged, its spread widens with the window.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F

from holo.errors import InputError
from holo.geometry import SE2
from holo.models.kinds import VolumeSource
from holo.models.pose_state import pose_state, stack_states
from holo.models.pose_volume import PoseVolume
from holo.models.template import margin_confidence


def search_volume(model: VolumeSource) -> PoseVolume:
    """``model.estimate_volume()``, refusing a model whose estimate is not picked from a pose volume."""
    volume = model.estimate_volume()
    if volume is None:
        raise InputError(
            "sequence.frames or sequence.future > 0 needs a model whose estimate is an exhaustive search (model.name="
            "template or orienternet, or model.coarse.enabled with model.coarse.refine_iterations=0)"
        )
    return volume


def calibration(
    model: VolumeSource, temperature: float | None = None, floor: float | None = None
) -> tuple[float, float]:
    """The fusion's (temperature, floor): those given, the others the model's
    (``fusion_calibration``: the search's, or the learned matcher's)."""
    t, f = model.fusion_calibration
    return float(t if temperature is None else temperature), float(f if floor is None else floor)


def spread_floor(floor_m: Any) -> tuple[float, float]:
    """``sequence.spread_floor_m`` checked: two finite metres >= 0 (along, across the heading)."""
    try:
        along, across = (float(v) for v in floor_m)
    except (TypeError, ValueError):
        raise InputError(
            f"sequence.spread_floor_m must be two numbers (along, across), got {floor_m!r}"
        ) from None
    if not (math.isfinite(along) and math.isfinite(across) and along >= 0 and across >= 0):
        raise InputError(f"sequence.spread_floor_m must be finite metres >= 0, got {list(floor_m)}")
    return along, across


def with_floor(std: torch.Tensor, floor_m: tuple[float, float]) -> torch.Tensor:
    """Posterior std [B, 2] (m, along / across) and the systematic floor -> the reported spread."""
    return torch.sqrt(std.square() + std.new_tensor(floor_m).square())


def with_spread(
    model: VolumeSource,
    out: dict,
    temperature: float | None = None,
    floor_m: tuple[float, float] = (0.0, 0.0),
) -> dict:
    """A model's outputs with ``position_std_m`` [B, 2] (along, across its heading) where its estimate is
    picked from a pose volume: the spread of that volume's posterior at the fusion's temperature
    (``calibration``: the one given, or the model's), with the systematic ``floor_m`` (``with_floor``)."""
    volume = model.estimate_volume()
    if volume is None or "pose_volume" not in out or "position_std_m" in out:
        return out
    temperature, _ = calibration(model, temperature)
    spread = volume.position_spread(out["pose_volume"] / temperature, out["pose_tile"][-1][:, 2])
    return {**out, "position_std_m": with_floor(spread, floor_m)}


@dataclass(frozen=True)
class _Past:
    log_post: torch.Tensor  # [n_yaw, 2r+1, 2r+1], clamped at the floor minus the floor (>= 0)
    prior: torch.Tensor  # [3] world pose, float64
    odometry: torch.Tensor  # [3] odometry pose, float64


@dataclass(frozen=True)
class _Keyframe:
    key: Hashable
    own: torch.Tensor  # its log-posterior clamped at the floor, -inf outside its support
    inside: torch.Tensor  # flat indices of its support's candidates
    past: _Past | None  # what other keyframes read of it (None: nothing searched, nothing to read)


class SequenceFusion:
    """Fuses a drive's keyframes given in time order (``push`` once per keyframe, ``flush`` after a
    drive's last), then ``estimates`` and ``outputs`` read the fused posteriors as a model's estimates."""

    def __init__(
        self,
        volume: PoseVolume,
        frames: int,
        temperature: float,
        floor: float,
        future: int = 0,
        spread_floor_m: tuple[float, float] = (0.0, 0.0),
        correlation: float = 0.0,
    ) -> None:
        if frames < 0:
            raise InputError(f"sequence.frames must be >= 0, got {frames}")
        if future < 0:
            raise InputError(f"sequence.future must be >= 0, got {future}")
        if not temperature > 0:
            raise InputError(f"sequence.temperature must be > 0, got {temperature}")
        if not (floor < 0 and math.isfinite(floor)):
            raise InputError(f"sequence.floor must be a finite log-probability < 0, got {floor}")
        if not 0.0 <= correlation < 1.0:
            raise InputError(f"sequence.correlation must be in [0, 1), got {correlation}")
        self.correlation = float(correlation)
        self.volume, self.frames, self.future = volume, frames, future
        self.temperature, self.floor = temperature, floor
        self.spread_floor_m = spread_floor(spread_floor_m)
        self.scene: str | None = None
        # The keyframe to fuse next is `future` from the end, with up to `frames` before it.
        self.window: deque[_Keyframe] = deque(maxlen=frames + future + 1)
        ns = volume.volume_shape[1]
        r, mpp = volume.shift_px, volume.map_grid.mpp
        sv = (torch.arange(ns, dtype=torch.float32) - r) * -mpp  # refine's cell -> metres (f or l)
        self._forward, self._left = sv[None, :, None], sv[None, None, :]
        self._yaw = volume.yaws.double().cpu()

    def reset(self) -> None:
        """Forget the drive (its keyframes still pending are dropped: ``flush`` first to keep them)."""
        self.scene = None
        self.window.clear()

    @property
    def pending(self) -> int:
        """Keyframes at the window's end not yet returned: those still waiting for their future."""
        return min(len(self.window), self.future)

    def source_cells(self, prior_t: torch.Tensor, odo_t: torch.Tensor, past: _Past) -> torch.Tensor:
        """[n_yaw, 2r+1, 2r+1, 3] continuous (yaw step, row, column) of keyframe t's candidates in the
        volume of a past keyframe: A ∘ c ∘ D for every candidate c (module docstring)."""
        a = SE2(prior_t.double()).relative_to(SE2(past.prior.double())).data
        d = SE2(past.odometry.double()).relative_to(SE2(odo_t.double())).data
        v, yaw = self.volume, self._yaw
        # c ∘ D, then A ∘ (c ∘ D), broadcast over (yaw, row, column); the yaws alone in float64.
        c, s = yaw.cos().float()[:, None, None], yaw.sin().float()[:, None, None]
        dx, dy = float(d[0]), float(d[1])
        x, y = self._forward + c * dx - s * dy, self._left + s * dx + c * dy
        ca, sa = math.cos(float(a[2])), math.sin(float(a[2]))
        fwd, left = float(a[0]) + ca * x - sa * y, float(a[1]) + sa * x + ca * y
        rel_yaw = yaw + float(d[2]) + float(a[2]) - float(yaw[0])
        k = (torch.atan2(torch.sin(rel_yaw), torch.cos(rel_yaw)) / v.yaw_step).float()
        r, mpp = v.shift_px, v.map_grid.mpp
        return torch.stack(torch.broadcast_tensors(k[:, None, None], r - fwd / mpp, r - left / mpp), -1)

    def _read(self, cells: torch.Tensor, log_post: torch.Tensor) -> torch.Tensor:
        """Trilinear read of a shifted log-posterior at continuous cells [..., 3] (0 outside: the floor)."""
        n_yaw, ns, _ = log_post.shape
        norm = lambda c, n: 2 * c / (n - 1) - 1 if n > 1 else torch.where(c.abs() <= 0.5, 0.0, 2.0)  # noqa: E731
        g = torch.stack([norm(cells[..., 2], ns), norm(cells[..., 1], ns), norm(cells[..., 0], n_yaw)], -1)
        g = g.to(log_post.device, log_post.dtype).reshape(1, 1, 1, -1, 3)
        out = F.grid_sample(log_post[None, None], g, align_corners=True, padding_mode="zeros")
        return out.view(cells.shape[:-1])

    def _keyframe(
        self, key: Hashable, score: torch.Tensor, prior: torch.Tensor, odometry: torch.Tensor
    ) -> _Keyframe:
        if score.shape != self.volume.volume_shape:
            raise InputError(
                f"sequence: a score volume of shape {tuple(score.shape)}, expected {self.volume.volume_shape}"
            )
        score = score.float()
        finite = torch.isfinite(score)
        inside = finite.flatten().nonzero()[:, 0]
        if not len(inside):  # nothing searched: nothing to fuse or for others to read
            return _Keyframe(key, score, inside, None)
        log_post = torch.log_softmax((score / self.temperature).flatten(), 0).view_as(score)
        own = log_post.clamp(min=self.floor).masked_fill(~finite, float("-inf"))
        shifted = (log_post.clamp(min=self.floor) - self.floor).masked_fill(~finite, 0.0)
        return _Keyframe(key, own, inside, _Past(shifted, prior.double().cpu(), odometry.double().cpu()))

    def _fused(self, j: int) -> tuple[Hashable, torch.Tensor]:
        """Keyframe ``j`` of the window with up to ``frames`` keyframes before it and ``future`` after."""
        kf = self.window[j]
        if kf.past is None:
            return kf.key, kf.own
        fused = kf.own.clone()
        flat = fused.view(-1)
        lo, hi = max(0, j - self.frames), min(len(self.window), j + self.future + 1)
        read = 0
        for i in range(lo, hi):
            other = self.window[i].past
            if i == j or other is None:
                continue
            cells = self.source_cells(kf.past.prior, kf.past.odometry, other).view(-1, 3)
            flat.index_add_(0, kf.inside, self._read(cells.to(flat.device)[kf.inside], other.log_post))
            read += 1
        return kf.key, fused / (1.0 + self.correlation * read)

    def push(
        self,
        key: Hashable,
        scene: str,
        score: torch.Tensor,
        prior: torch.Tensor,
        odometry: torch.Tensor,
    ) -> list[tuple[Hashable, torch.Tensor]]:
        """One keyframe, in time order: its search scores [n_yaw, 2r+1, 2r+1] (-inf outside the support),
        prior [3] and odometry pose [3] (world frame and any fixed odometry frame of the drive) ->
        ``(key, fused log-posterior)`` of every keyframe that is now complete: the one ``future``
        keyframes back, and first those of the previous drive still pending when ``scene`` changes."""
        ready = self.flush() if scene != self.scene else []
        self.scene = scene
        self.window.append(self._keyframe(key, score, prior, odometry))
        if len(self.window) > self.future:
            ready.append(self._fused(len(self.window) - 1 - self.future))
        return ready

    def flush(self) -> list[tuple[Hashable, torch.Tensor]]:
        """The drive's pending keyframes, fused with the future keyframes they have; then a new drive."""
        n = len(self.window)
        ready = [self._fused(j) for j in range(n - self.pending, n)]
        self.reset()
        return ready

    def estimates(
        self, ready: list[tuple[Hashable, torch.Tensor]]
    ) -> tuple[list[Hashable], torch.Tensor, torch.Tensor, torch.Tensor]:
        """``push`` / ``flush``'s fused log-posteriors, refined together (``PoseVolume.refine``) -> their
        keys, relative poses [B, 3] (forward m, left m, yaw rad in the prior's tile), margins [B] and
        the fused posteriors' spread along and across the heading [B, 2] (``PoseVolume.position_spread``,
        with the systematic floor: ``with_floor``)."""
        if not ready:
            raise InputError("sequence: no fused keyframe to estimate (push returned none yet)")
        fused = torch.stack([f for _, f in ready])
        pose, _, margin = self.volume.refine(fused)
        spread = with_floor(self.volume.position_spread(fused, pose[:, 2]), self.spread_floor_m)
        return [key for key, _ in ready], pose, margin, spread

    def outputs(self, pose: torch.Tensor, margin: torch.Tensor, spread: torch.Tensor) -> dict[str, Any]:
        """Fused estimates [B, 3], their margins [B] and spreads [B, 2] (``estimates``') as a model's
        final-estimate outputs: pose states (docs/model.md), ``confidence`` (monotone in the margin) and
        ``position_std_m``."""
        states = stack_states([pose_state(pose, self.volume.bev_grid, self.volume.map_grid)])
        return {**states, "confidence": margin_confidence(margin), "position_std_m": spread}
