"""The pose volume shared by holo's exhaustive matchers: every yaw x every translation of a BEV over a tile.

A BEV-frame source (class probabilities for ``model.name: template``, learned features for
``orienternet``) is box-filtered to the map resolution and resampled at every candidate yaw (one
``grid_sample`` per chunk of yaws); each rotated template is then cross-correlated with a tile-frame
map source over every integer translation at once, by FFT, and the channels are summed:

    V[k, i, j] = Σ_c Σ_u map_c(u + s_ij) · tpl_c,k(u),

for yaw k and shift s_ij (rows: v, columns: u, in map pixels). Candidates outside the prior's support
are -inf: the square of world-axis offsets within ±noise_m that ``holo.data.priors`` draws from
(``support: box``, which needs the prior's yaw to orient it in the heading-up tile), or the disk that
holds that square at any yaw (``disk``, and ``box`` without the prior's yaw). ``refine`` reads the best
candidate with parabolic sub-pixel / sub-step refinement; ``cell_of`` maps a pose to its candidate (for
a likelihood loss over the volume).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from holo.config.schema import SearchSection
from holo.errors import InputError
from holo.geometry import GridSpec


def _good_fft_size(n: int) -> int:
    """Smallest m >= n whose prime factors are 2, 3 and 5 (fast for pocketfft)."""
    m = n
    while True:
        k = m
        for p in (2, 3, 5):
            while k % p == 0:
                k //= p
        if k == 1:
            return m
        m += 1


def _template_size(half_m: float, map_px: int, mpp: float) -> int:
    """Template side in map pixels covering ±half_m with a pixel to spare, of the same parity as the map."""
    k = math.ceil(2 * half_m / mpp) + 2
    return k + (k - map_px) % 2


def _box_kernel(ratio: float) -> torch.Tensor:
    """1-D weights of a box ``ratio`` pixels wide, centred on a pixel, integrated over each pixel."""
    if ratio <= 1.0 + 1e-6:
        return torch.ones(1)
    half = math.ceil(ratio / 2 - 0.5 - 1e-6)
    d = torch.arange(-half, half + 1, dtype=torch.float64)
    w = (
        torch.minimum(d + 0.5, torch.tensor(ratio / 2)) - torch.maximum(d - 0.5, torch.tensor(-ratio / 2))
    ).clamp(min=0)
    return (w / w.sum()).float()


def _parabola(s_minus: torch.Tensor, s0: torch.Tensor, s_plus: torch.Tensor) -> torch.Tensor:
    """Offset in [-0.5, 0.5] of the vertex of the parabola through three samples; 0 where not a maximum."""
    den = s_minus - 2 * s0 + s_plus
    ok = torch.isfinite(s_minus) & torch.isfinite(s_plus) & (den < 0)
    off = 0.5 * (s_minus - s_plus) / torch.where(ok, den, torch.ones_like(den))
    return torch.where(ok, off.clamp(-0.5, 0.5), torch.zeros_like(off))


def _unit(index: torch.Tensor, n: int) -> torch.Tensor:
    """Continuous indices 0..n-1 -> grid_sample's [-1, 1] with align_corners=True."""
    return 2 * index / max(n - 1, 1) - 1


#: The supports a search can be restricted to (``model.template.support`` etc.).
SUPPORTS = ("box", "disk")


class PoseVolume(nn.Module):
    """Candidate poses of a BEV grid over a map tile: yaws within ±(noise_deg + yaw_margin_deg) of the
    prior at ``yaw_step_deg``; map-pixel shifts whose world offset lies within ±(noise_m +
    translation_margin_m) per axis and within the disk below (``support='box'``, given the prior's yaw), or
    within ``noise_m·√2 + translation_margin_m`` of the prior (``'disk'``, or no prior yaw)."""

    def __init__(
        self,
        bev_grid: GridSpec,
        map_grid: GridSpec,
        noise_m: float,
        noise_deg: float,
        yaw_step_deg: float = SearchSection.yaw_step_deg,
        yaw_margin_deg: float = SearchSection.yaw_margin_deg,
        translation_margin_m: float = SearchSection.translation_margin_m,
        yaw_chunk: int = SearchSection.yaw_chunk,
        support: str = SearchSection.support,
    ) -> None:
        super().__init__()
        if not yaw_step_deg > 0 or yaw_margin_deg < 0 or translation_margin_m < 0 or yaw_chunk < 1:
            raise InputError("pose search: yaw_step_deg must be > 0, margins >= 0, yaw_chunk >= 1")
        if support not in SUPPORTS:
            raise InputError(f"pose search: support must be one of {', '.join(SUPPORTS)}, got {support!r}")
        self.support = support
        self.noise_m, self.noise_deg = float(noise_m), float(noise_deg)
        self.translation_margin_m, self.yaw_margin_deg = float(translation_margin_m), float(yaw_margin_deg)
        self.half_box_m = noise_m + translation_margin_m
        self.bev_grid, self.map_grid = bev_grid, map_grid
        self.yaw_chunk = yaw_chunk
        self.yaw_step = math.radians(yaw_step_deg)
        n_yaw = math.ceil((noise_deg + yaw_margin_deg) / yaw_step_deg - 1e-9)
        self.register_buffer(
            "yaws", torch.arange(-n_yaw, n_yaw + 1, dtype=torch.float64) * self.yaw_step, False
        )
        # Translations: a disk that holds every offset of a ±noise_m-per-axis prior, whatever its yaw.
        self.radius_m = noise_m * math.sqrt(2.0) + translation_margin_m
        r = min(math.ceil(self.radius_m / map_grid.mpp), map_grid.height // 2, map_grid.width // 2)
        self.shift_px = r
        # Template (rotated BEV at map resolution): big enough for the BEV at any candidate yaw, with the
        # map's parity so that integer shifts put template pixel centres on tile pixel centres.
        c, s = self.yaws.cos().abs(), self.yaws.sin().abs()
        half_f = float((c * bev_grid.height_m + s * bev_grid.width_m).max()) / 2
        half_l = float((s * bev_grid.height_m + c * bev_grid.width_m).max()) / 2
        self.tpl_hw = (
            _template_size(half_f, map_grid.height, map_grid.mpp),
            _template_size(half_l, map_grid.width, map_grid.mpp),
        )
        # Anti-aliasing: the BEV is box-filtered to the (coarser) map resolution before resampling.
        self.register_buffer("box", _box_kernel(map_grid.mpp / bev_grid.mpp), False)
        # FFT size: no circular wrap-around for any searched shift (see ``correlate``).
        (kh, kw), (hm, wm) = self.tpl_hw, (map_grid.height, map_grid.width)
        self.offset = ((hm - kh) // 2, (wm - kw) // 2)
        self.fft_hw = tuple(
            _good_fft_size(max(k, size, k + o + r, size - (o - r)))
            for k, o, size in ((kh, self.offset[0], hm), (kw, self.offset[1], wm))
        )
        self.register_buffer("sample_grid", self._sample_grid(), False)

    @property
    def volume_shape(self) -> tuple[int, int, int]:
        """(n_yaw, 2r+1, 2r+1): the candidates of one sample."""
        n = 2 * self.shift_px + 1
        return (len(self.yaws), n, n)

    def _sample_grid(self) -> torch.Tensor:
        """[n_yaw, Kh, Kw, 2] normalised BEV coordinates of the template's pixel centres."""
        (kh, kw), mpp = self.tpl_hw, self.map_grid.mpp
        dv = torch.arange(kh, dtype=torch.float64) + 0.5 - kh / 2.0  # template px from its centre
        du = torch.arange(kw, dtype=torch.float64) + 0.5 - kw / 2.0
        dv, du = torch.meshgrid(dv, du, indexing="ij")
        df, dl = -dv * mpp, -du * mpp  # tile-frame metres from the ego position
        c, s = torch.cos(self.yaws)[:, None, None], torch.sin(self.yaws)[:, None, None]
        f, l = c * df + s * dl, -s * df + c * dl  # R(-yaw): into the ego (BEV) frame
        g = self.bev_grid
        u, v = g.width / 2.0 - l / g.mpp, g.height / 2.0 - f / g.mpp
        return torch.stack([2 * u / g.width - 1, 2 * v / g.height - 1], -1).float()

    def prefilter(self, src: torch.Tensor) -> torch.Tensor:
        """[B, C, Hb, Wb] BEV-frame source box-filtered to the map resolution (zero padding)."""
        if self.box.numel() == 1:
            return src
        pad, (b, c, h, w) = self.box.numel() // 2, src.shape
        src = F.conv2d(src.reshape(b * c, 1, h, w), self.box.view(1, 1, -1, 1), padding=(pad, 0))
        return F.conv2d(src, self.box.view(1, 1, 1, -1), padding=(0, pad)).reshape(b, c, h, w)

    def correlate(self, src: torch.Tensor, map_src: torch.Tensor) -> torch.Tensor:
        """Prefiltered BEV source [B, C, Hb, Wb] and map source [B, C, Hm, Wm] (zero outside the tile) ->
        V [B, n_yaw, 2r+1, 2r+1], finite everywhere (``mask`` sets the candidates off the disk to -inf
        once any scaling is done: a gradient through -inf would be NaN). Differentiable in both."""
        bsz, ch = src.shape[:2]
        map_fft = torch.fft.rfft2(map_src, s=self.fft_hw)
        r, (oh, ow), (kh, kw) = self.shift_px, self.offset, self.tpl_hw
        sv = torch.arange(-r, r + 1, device=src.device)
        rows, cols = (sv + oh) % self.fft_hw[0], (sv + ow) % self.fft_hw[1]
        flat = src.reshape(1, bsz * ch, *src.shape[-2:])
        out = []
        for grid in self.sample_grid.split(self.yaw_chunk):
            k = grid.shape[0]
            # All yaws of the chunk stacked along the output height: one sample, no copies of the BEV.
            tpl = F.grid_sample(flat, grid.reshape(1, k * kh, kw, 2), align_corners=False)
            tpl = tpl.view(bsz, ch, k, kh, kw).permute(2, 1, 0, 3, 4)  # [k, C, B, Kh, Kw]
            tpl_fft = torch.fft.rfft2(tpl, s=self.fft_hw)
            # corr[s] = Σ_i map[i + s] tpl[i]: the product with the conjugate, summed over the channels.
            corr = torch.fft.irfft2((map_fft.transpose(0, 1)[None] * tpl_fft.conj()).sum(1), s=self.fft_hw)
            out.append(corr[:, :, rows][:, :, :, cols])
        return torch.cat(out, 0).transpose(0, 1)  # [B, n_yaw, 2r+1, 2r+1]

    def outside(
        self, prior_yaw: torch.Tensor | None, device: torch.device, noise_m: torch.Tensor | None = None
    ) -> torch.Tensor:
        """[B or 1, 1, 2r+1, 2r+1] True for the shifts outside the support (see the class), or with
        ``noise_m`` [B] outside each sample's own ±noise_m prior range (plus the margin).

        ``prior_yaw`` [B] is the prior's world yaw (the tile's heading): the offset of shift (i, j),
        forward f = -(i - r)·mpp and left l = -(j - r)·mpp in the tile, is R(prior_yaw)·(f, l) in the world.
        """
        sv = torch.arange(-self.shift_px, self.shift_px + 1, device=device, dtype=torch.float64)
        f, l = -sv[:, None] * self.map_grid.mpp, -sv[None, :] * self.map_grid.mpp
        if noise_m is None:
            radius, half = self.radius_m, self.half_box_m
        else:
            noise_m = noise_m.to(device, torch.float64)[:, None, None, None]
            radius = noise_m * math.sqrt(2.0) + self.translation_margin_m
            half = noise_m + self.translation_margin_m
        off_disk = torch.hypot(f, l)[None, None] > radius + 1e-6
        if self.support == "disk" or prior_yaw is None:
            return off_disk
        c = torch.cos(prior_yaw.to(device, torch.float64))[:, None, None, None]
        s = torch.sin(prior_yaw.to(device, torch.float64))[:, None, None, None]
        east, north = c * f - s * l, s * f + c * l
        # The disk cuts the margin's corners only: the prior's own square lies inside it.
        return off_disk | (torch.maximum(east.abs(), north.abs()) > half + 1e-6)

    def mask(self, score: torch.Tensor, prior_yaw: torch.Tensor | None = None) -> torch.Tensor:
        """Scores [B, n_yaw, 2r+1, 2r+1] with the candidates outside the support set to -inf."""
        return score.masked_fill(self.outside(prior_yaw, score.device), float("-inf"))

    def restrict(
        self,
        score: torch.Tensor,
        prior_yaw: torch.Tensor | None,
        noise_m: torch.Tensor,
        noise_deg: torch.Tensor,
    ) -> torch.Tensor:
        """Scores [B, n_yaw, 2r+1, 2r+1] with the candidates outside each sample's own prior range set
        to -inf: ±``noise_m`` [B] per axis and ±``noise_deg`` [B] (plus this volume's margins), within
        the ranges the volume was built for (``InputError`` otherwise)."""
        noise_m, noise_deg = noise_m.double().cpu(), noise_deg.double().cpu()
        for name, v, most in (("m", noise_m, self.noise_m), ("deg", noise_deg, self.noise_deg)):
            bad = ~(torch.isfinite(v) & (v > 0) & (v <= most + 1e-9))
            if bad.any():
                raise InputError(
                    f"prior uncertainty {float(v[bad][0]):g} {name} must be > 0 and within the model's "
                    f"search range of {most:g} {name} (data.noise_{name})"
                )
        dev = score.device
        yaw_out = self.yaws.abs().cpu()[None] > torch.deg2rad(noise_deg + self.yaw_margin_deg)[:, None] + 1e-9
        out = yaw_out.to(dev)[:, :, None, None] | self.outside(prior_yaw, dev, noise_m)
        return score.masked_fill(out, float("-inf"))

    def refine(self, score: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Best candidate with parabolic sub-pixel / sub-step refinement.

        Returns the relative pose [B, 3] (forward m, left m, yaw rad), its score [B], and the margin [B]
        over the best candidate more than 3 map cells away at any yaw (a confidence).
        """
        bsz, _, ns, _ = score.shape
        flat = score.reshape(bsz, -1)
        best, idx = flat.max(1)
        k, rem = idx // (ns * ns), idx % (ns * ns)
        i, j = rem // ns, rem % ns
        bi = torch.arange(bsz, device=score.device)
        pad = F.pad(score, (1, 1, 1, 1), value=float("-inf"))  # neighbours outside the search: no fit
        di = _parabola(pad[bi, k, i, j + 1], best, pad[bi, k, i + 2, j + 1])
        dj = _parabola(pad[bi, k, i + 1, j], best, pad[bi, k, i + 1, j + 2])
        # Yaw: the parabola through the best score over all shifts at the neighbouring yaws.
        profile = F.pad(score.flatten(2).max(2).values, (1, 1), value=float("-inf"))
        dk = _parabola(profile[bi, k], best, profile[bi, k + 2])
        r = self.shift_px
        uv = torch.stack(
            [self.map_grid.width / 2.0 + (j - r) + dj, self.map_grid.height / 2.0 + (i - r) + di], -1
        )
        fl = self.map_grid.pixel_to_metric(uv.double())
        yaw = self.yaws[k] + dk.double() * self.yaw_step
        pose = torch.cat([fl, yaw[:, None]], -1).float()
        # Runner-up: best score outside a 3-cell disk around the winner, over all yaws.
        per_shift = score.max(1).values
        sv = torch.arange(ns, device=score.device)
        near = (sv[None, :, None] - i[:, None, None]) ** 2 + (sv[None, None, :] - j[:, None, None]) ** 2 <= 9
        second = per_shift.masked_fill(near, float("-inf")).flatten(1).max(1).values
        margin = torch.where(torch.isfinite(second), best - second, torch.full_like(best, float("inf")))
        return pose, best, margin

    def position_spread(self, log_post: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
        """Standard deviations (m) [B, 2] of the position along and across the heading ``yaw`` [B]
        (radians in the tile) under the posterior ∝ exp(``log_post``) over the candidates [B, n_yaw,
        2r+1, 2r+1] (-inf outside the support), its yaws marginalised: how far along its road, and
        across it, an estimate is uncertain."""
        _, _, ns, _ = log_post.shape
        p = torch.softmax(log_post.double().flatten(1), 1).view_as(log_post).sum(1)  # [B, ns, ns]
        sv = torch.arange(ns, device=log_post.device, dtype=torch.float64) - self.shift_px
        u, v = torch.broadcast_tensors(
            self.map_grid.width / 2.0 + sv[None, :], self.map_grid.height / 2.0 + sv[:, None]
        )
        xy = self.map_grid.pixel_to_metric(torch.stack([u, v], -1).reshape(-1, 2)).view(ns, ns, 2)
        d = xy[None] - torch.einsum("bij,ijc->bc", p, xy)[:, None, None]
        cov = torch.einsum("bij,bijc,bijd->bcd", p, d, d)
        c, s = torch.cos(yaw.double()), torch.sin(yaw.double())
        axes = torch.stack(
            [torch.stack([c, s], -1), torch.stack([-s, c], -1)], 1
        )  # [B, 2 (along, across), 2]
        return torch.einsum("bkc,bcd,bkd->bk", axes, cov, axes).clamp(min=0).sqrt().float()

    def fractional_cell(self, pose_tile: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Relative poses [..., 3] -> continuous (yaw, row, column) indices [...] into the volume
        (float64; integers at the candidates)."""
        uv = self.map_grid.metric_to_pixel(pose_tile[..., :2].reshape(-1, 2).double())
        uv = uv.view(*pose_tile.shape[:-1], 2)
        r = self.shift_px
        dyaw = pose_tile[..., 2].double() - self.yaws[0]
        k = torch.atan2(torch.sin(dyaw), torch.cos(dyaw)) / self.yaw_step
        return k, uv[..., 1] - self.map_grid.height / 2.0 + r, uv[..., 0] - self.map_grid.width / 2.0 + r

    def sample(self, score: torch.Tensor, pose_tile: torch.Tensor) -> torch.Tensor:
        """Scores [B, n_yaw, 2r+1, 2r+1] read at relative poses [B, K, 3] by trilinear interpolation
        between the candidates -> [B, K]. Outside the support, and beyond the searched shifts and
        yaws, a pose gets the sample's lowest finite score (a finite floor keeps the sum with other
        evidence finite)."""
        b, k, _ = pose_tile.shape
        n_yaw, ns, _ = self.volume_shape
        finite = torch.isfinite(score)
        low = score.masked_fill(~finite, float("inf")).flatten(1).amin(1)
        low = torch.where(torch.isfinite(low), low, torch.zeros_like(low))
        filled = torch.where(finite, score, low[:, None, None, None])
        kk, i, j = self.fractional_cell(pose_tile)
        grid = torch.stack([_unit(j, ns), _unit(i, ns), _unit(kk, n_yaw)], -1).view(b, 1, 1, k, 3)
        out = F.grid_sample(
            filled[:, None].float(), grid.float(), mode="bilinear", padding_mode="border", align_corners=True
        )
        inside = (j >= 0) & (j <= ns - 1) & (i >= 0) & (i <= ns - 1) & (kk >= 0) & (kk <= n_yaw - 1)
        return torch.where(inside, out.view(b, k), low[:, None].float())

    def cell_of(self, pose_tile: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Nearest candidate of relative poses [B, 3] -> (flat index [B] into the volume, inside [B]:
        False where the pose lies outside the searched yaws or shifts)."""
        k, i, j = (torch.round(x).long() for x in self.fractional_cell(pose_tile))
        n_yaw, ns, _ = self.volume_shape
        inside = (k >= 0) & (k < n_yaw) & (i >= 0) & (i < ns) & (j >= 0) & (j < ns)
        idx = (k.clamp(0, n_yaw - 1) * ns + i.clamp(0, ns - 1)) * ns + j.clamp(0, ns - 1)
        return idx, inside


def batch_prior_yaw(batch: dict) -> torch.Tensor | None:
    """The prior's world yaw [B] that orients a ``box`` support, None where the batch has no ``pose_prior``."""
    prior = batch.get("pose_prior")
    return None if prior is None else prior[:, 2]


def volume_nll(log_volume: torch.Tensor, volume: PoseVolume, pose_gt_tile: torch.Tensor) -> torch.Tensor:
    """Mean negative log-likelihood of the true poses' cells (poses outside the search are left out)."""
    idx, inside = volume.cell_of(pose_gt_tile)
    ll = log_volume.flatten(1).gather(1, idx[:, None])[:, 0]
    ok = inside & torch.isfinite(ll)
    return -torch.where(ok, ll, torch.zeros_like(ll)).sum() / ok.sum().clamp(min=1)
