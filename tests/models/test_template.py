"""The non-learned template matcher (holo.models.template): exhaustive search of BEV masks on the tile."""

from __future__ import annotations

import math

import pytest
import torch
from model_batches import load_config, make_batch

from holo.config import grids
from holo.errors import InputError
from holo.geometry import SE2, GridSpec, angle_diff, homography_to_relative_pose, relative_pose_to_homography
from holo.inference import build_from_config, world_poses
from holo.models import build_loss, build_model
from holo.models.class_model import ClassModel
from holo.models.fit_search import fit_class_models
from holo.models.template import TemplateMatcher

#: Poses relative to the prior (forward m, left m, yaw rad), within ±30 m / ±30° of it.
POSES = [(12.3, -20.6, 0.41), (-25.2, 8.7, -0.33), (3.4, 27.1, 0.05)]


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _segment_distance(p: torch.Tensor, seg: torch.Tensor) -> torch.Tensor:
    """[N, 2] points, [S, 2, 2] segments -> [N] distance to the nearest segment."""
    a, b = seg[:, 0], seg[:, 1]
    ab = b - a
    t = (((p[:, None] - a) * ab).sum(-1) / (ab * ab).sum(-1)).clamp(0, 1)
    return (p[:, None] - (a + t[..., None] * ab)).norm(dim=-1).min(1).values


class World:
    """Random straight roads and round buildings, evaluated exactly at any point (metres, tile frame)."""

    def __init__(self, seed: int, extent_m: float = 70.0) -> None:
        g = torch.Generator().manual_seed(seed)
        u = lambda *s: (torch.rand(*s, generator=g, dtype=torch.float64) * 2 - 1) * extent_m  # noqa: E731
        self.roads = u(7, 2, 2)
        self.centres, self.radii = u(40, 2), 2.0 + 6.0 * torch.rand(40, generator=g, dtype=torch.float64)
        self.half_width = 3.5

    def masks(self, p: torch.Tensor, line_m: float | None = None) -> torch.Tensor:
        """[2, N] (road, building) at [N, 2] points: drivable band, or a centre line ``line_m`` wide."""
        road = _segment_distance(p, self.roads) <= (self.half_width if line_m is None else line_m / 2)
        building = ((p[:, None] - self.centres).norm(dim=-1) <= self.radii).any(1) & ~road
        return torch.stack([road, building]).float()

    def map_tile(self, grid: GridSpec) -> torch.Tensor:
        """[2, H, W] tile centred on the origin: roads as 1-px centre lines, filled buildings."""
        fl = grid.pixel_to_metric(grid.pixel_centers(torch.float64)).reshape(-1, 2)
        m = self.masks(fl, line_m=grid.mpp)
        m[1] = self.masks(fl)[1]
        return m.view(2, grid.height, grid.width)

    def bev(self, grid: GridSpec, rel: torch.Tensor) -> torch.Tensor:
        """[2, H, W] BEV masks of an ego at ``rel`` (forward, left, yaw) in the tile frame."""
        ego = grid.pixel_to_metric(grid.pixel_centers(torch.float64)).reshape(-1, 2)
        return self.masks(SE2(rel).apply(ego)).view(2, grid.height, grid.width)


#: The world's own class model: drivable within the road's half-width of a centre line.
EXACT = dict(
    road=ClassModel(bands_m=(3.5,), probs=(0.9, 0.05), marginal=0.2),
    building=ClassModel(bands_m=(0.0,), probs=(0.9, 0.05), marginal=0.2),
)


def _batch(world: World, bev: GridSpec, map_grid: GridSpec, poses) -> dict[str, torch.Tensor]:
    rel = torch.tensor(poses, dtype=torch.float64)
    return {
        "map": world.map_tile(map_grid).expand(len(poses), -1, -1, -1).float(),
        "bev_target": torch.stack([world.bev(bev, r) for r in rel]).float(),
        "pose_gt_tile": rel.float(),
        "H_gt": relative_pose_to_homography(SE2(rel), bev, map_grid).float(),
    }


def _check_found(out: dict, gt: torch.Tensor, map_grid: GridSpec, yaw_step_deg: float) -> None:
    pose = out["pose_tile"][0].double()
    assert (pose[:, :2] - gt[:, :2].double()).norm(dim=-1).max() < map_grid.mpp
    assert angle_diff(pose[:, 2], gt[:, 2].double()).abs().max() < math.radians(yaw_step_deg)


@pytest.mark.parametrize("model", ["exact", "default"])
def test_finds_a_known_pose_to_a_cell_and_a_yaw_step(model):
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    matcher = TemplateMatcher(bev, map_grid, 30.0, 30.0, **(EXACT if model == "exact" else {}))
    batch = _batch(World(0), bev, map_grid, POSES)
    out = matcher(batch)
    _check_found(out, batch["pose_gt_tile"], map_grid, 1.0)
    # Homography, corners and pose agree (pose -> H as the rest of holo does it).
    rel = homography_to_relative_pose(out["homography"][0].double(), bev, map_grid)
    torch.testing.assert_close(rel.data.float(), out["pose_tile"][0], atol=1e-3, rtol=0)
    assert out["valid"][0].all() and (out["search_margin"] > 0).all()


def test_sub_cell_refinement_beats_the_grid():
    """Off-grid poses come out closer than the half cell / half step of the search grid."""
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    poses = [(10.37, -5.71, 0.123), (-7.62, 14.45, -0.2277)]
    out = TemplateMatcher(bev, map_grid, 30.0, 30.0, **EXACT)(_batch(World(1), bev, map_grid, poses))
    err = out["pose_tile"][0].double() - torch.tensor(poses, dtype=torch.float64)
    assert err[:, :2].norm(dim=-1).max() < 0.35 and err[:, 2].abs().max() < math.radians(0.4)


def test_fitted_class_models_recover_the_world():
    """Band probabilities fitted at the true poses: drivable near centre lines, buildings inside footprints."""
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    bands = dict(
        road=ClassModel(bands_m=(2.0, 5.0), probs=(0.5, 0.5, 0.5), marginal=0.5),
        building=ClassModel(bands_m=(0.0,), probs=(0.5, 0.5), marginal=0.5),
    )
    fitted = fit_class_models(
        TemplateMatcher(bev, map_grid, 30.0, 30.0, **bands), [_batch(World(4), bev, map_grid, POSES)]
    )
    assert list(fitted) == ["road", "building"]
    (road,), (building,) = fitted["road"], fitted["building"]
    assert road.probs[0] > 0.95 and 0.2 < road.probs[1] < 0.8 and road.probs[2] < 0.05
    assert building.probs[0] > 0.9 and building.probs[1] < 0.05 and 0 < road.marginal < 0.5


def test_the_batch_prior_orients_the_box_support():
    """With ``pose_prior`` in the batch the search keeps to the prior's square of world offsets: a pose
    (28, 28) m ahead-left of a north-east prior is 39.6 m north of it, which no ±30 m prior allows."""
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    rel = [*POSES, (28.0, 28.0, 0.1)]
    batch = _batch(World(0), bev, map_grid, rel)
    batch["pose_prior"] = torch.tensor([[0.0, 0.0, 0.0]] * 3 + [[0.0, 0.0, math.pi / 4]], dtype=torch.float64)
    gt = batch["pose_gt_tile"]
    for support in ("box", "disk"):
        out = TemplateMatcher(bev, map_grid, 30.0, 30.0, support=support, **EXACT)(batch)
        err = (out["pose_tile"][0][:, :2] - gt[:, :2]).norm(dim=-1)
        assert (err[:3] < map_grid.mpp).all()  # world offsets within ±30 m: found either way
        assert bool(err[3] < map_grid.mpp) is (support == "disk")
        assert bool(torch.isfinite(out["search_score"]).all())


def test_prior_yaw_near_pi_wraps_in_the_world_pose():
    """The search is relative to the prior; the world pose prior ∘ estimate wraps across ±pi."""
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    rel = torch.tensor([(5.0, -8.0, 0.45), (-6.0, 3.0, -0.45)], dtype=torch.float64)
    prior = torch.tensor([(100.0, -40.0, math.pi - 0.1), (-3.0, 7.0, -math.pi + 0.1)], dtype=torch.float64)
    gt = SE2(prior).compose(SE2(rel)).data
    assert (gt[:, 2].abs() > math.pi - 0.4).all() and (torch.sign(gt[:, 2]) != torch.sign(prior[:, 2])).all()
    out = TemplateMatcher(bev, map_grid, 30.0, 30.0, **EXACT)(_batch(World(2), bev, map_grid, rel.tolist()))
    world = world_poses(prior, out["pose_tile"][0])
    assert (world[:, :2] - gt[:, :2]).norm(dim=-1).max() < map_grid.mpp
    assert angle_diff(world[:, 2], gt[:, 2]).abs().max() < math.radians(1.0)
    assert (world[:, 2].abs() <= math.pi).all()


def test_non_square_grids_and_resolutions():
    """BEV 40 x 64 m at 0.4 m/px (100 x 160 px), map 96 x 128 m at 1 m/px, 0.5° steps."""
    bev, map_grid = GridSpec(100, 160, 0.4), GridSpec(96, 128, 1.0)
    matcher = TemplateMatcher(bev, map_grid, 20.0, 25.0, yaw_step_deg=0.5, **EXACT)
    assert matcher.tpl_hw[0] % 2 == map_grid.height % 2 and matcher.tpl_hw[1] % 2 == map_grid.width % 2
    poses = [(8.2, -15.3, 0.3), (-14.0, 10.4, -0.38)]
    batch = _batch(World(3), bev, map_grid, poses)
    _check_found(matcher(batch), batch["pose_gt_tile"], map_grid, 0.5)
    # Odd map sizes too (template parity follows the map's).
    odd = GridSpec(97, 121, 1.0)
    batch = _batch(World(3), bev, odd, poses)
    _check_found(TemplateMatcher(bev, odd, 20.0, 25.0, **EXACT)(batch), batch["pose_gt_tile"], odd, 1.0)


def test_builds_from_the_config_and_follows_the_output_contract():
    cfg = load_config("template_oracle.yaml")
    model = build_model(cfg).eval()
    assert isinstance(model, TemplateMatcher) and not list(model.parameters())
    bev, map_grid = grids(cfg)
    batch = make_batch(cfg, batch=2, exact_warp=True)
    with torch.no_grad():
        out = model(batch)
    for key, shape in (
        ("pose_tile", (2, 3)),
        ("homography", (2, 3, 3)),
        ("corners", (2, 4, 2)),
        ("valid", (2,)),
    ):
        assert len(out[key]) == 1 and out[key][0].shape == shape, key
    assert out["bev_logits"].shape == (2, 2, bev.height, bev.width)
    assert out["map_logits"].shape == (2, 2, map_grid.height, map_grid.width)
    assert out["search_score"].shape == out["confidence"].shape == (2,)
    h = relative_pose_to_homography(SE2(out["pose_tile"][0].double()), bev, map_grid).float()
    torch.testing.assert_close(out["homography"][0], h)
    # ``search`` (HOLO's coarse stage) is the same search on given probabilities.
    pose, score, margin = model.search(batch["bev_target"], batch["map"])
    torch.testing.assert_close(pose, out["pose_tile"][0])
    torch.testing.assert_close(score, out["search_score"])
    torch.testing.assert_close(margin, out["search_margin"])
    total, _ = build_loss(cfg)(out, batch)  # the evaluation's loss runs on it
    assert torch.isfinite(total)


def test_config_errors_name_the_field():
    cfg = load_config("template_oracle.yaml", **{"model.bev_input": "camera"})
    with pytest.raises(InputError, match="bev_checkpoint"):
        build_model(cfg)
    cfg = load_config("template_oracle.yaml", **{"model.template.support": "square"})
    with pytest.raises(InputError, match=r"model\.template: pose search: support must be one of box, disk"):
        build_model(cfg)
    cfg = load_config("template_oracle.yaml", **{"model.template.road.probs": [0.9, 0.1]})
    with pytest.raises(InputError, match="probs"):
        build_model(cfg)
    assert build_model(load_config("template_oracle.yaml", **{"model.template.occlusion": True})).occlusion
    model = build_model(load_config("template_oracle.yaml"))
    assert not model.occlusion
    with pytest.raises(InputError, match="map"):
        model({"map": torch.zeros(1, 2, 64, 64), "bev_target": torch.zeros(1, 2, 128, 128)})


def test_predicted_bev_of_a_camera_checkpoint(tmp_path):
    """``model.template.bev_checkpoint``: the camera model's BEV head, sigmoid of its bev_logits."""
    from holo_testing import save_checkpoint

    camera = load_config("holo_synth_cpu.yaml")
    ckpt = save_checkpoint(camera, tmp_path / "camera.ckpt")
    cfg = load_config(
        "template_oracle.yaml", **{"model.bev_input": "camera", "model.template.bev_checkpoint": str(ckpt)}
    )
    with pytest.raises(InputError, match="bev_checkpoint"):  # the factory itself reads no file
        build_model(cfg)
    model = build_from_config(cfg).eval()
    assert model.bev_network() is model.bev
    batch = make_batch(cfg, batch=1)
    with torch.no_grad():
        out = model(batch)
        _, logits = model.bev(batch)
    torch.testing.assert_close(out["bev_logits"], logits)
    assert torch.isfinite(out["pose_tile"][0]).all()
    wrong = load_config(
        "template_oracle.yaml",
        **{"model.bev_input": "camera", "model.template.bev_checkpoint": str(ckpt), "grid.bev.mpp": 0.25},
    )
    with pytest.raises(InputError, match="BEV grid"):
        build_from_config(wrong)


def test_evaluate_without_a_checkpoint(synth_root, tmp_path):
    """``holo eval`` builds the weightless model from the config; a learned one still needs a checkpoint."""
    import json

    from holo.cli.main import main
    from holo.config import load_config as load_full
    from holo.train.evaluate import evaluate
    from holo_testing import CONFIGS

    out = tmp_path / "eval.json"
    args = [
        "eval",
        str(CONFIGS / "template_oracle.yaml"),
        "--split",
        "all",
        "--limit",
        "3",
        "--json",
        str(out),
    ]
    assert main([*args, f"data.dataroot={synth_root}", "data.on_error=skip", "train.batch_size=3"]) == 0
    rep = json.loads(out.read_text())
    assert rep["n"] >= 1 and rep["checkpoint"] is None and len(rep["samples"]["position_m"]) == rep["n"]
    assert rep["ape_m"] < rep["prior"]["ape_m"]
    with pytest.raises(InputError, match="--checkpoint"):
        evaluate(load_full(CONFIGS / "holo_synth_oracle.yaml"), None)


def test_range_rings_fit_a_blurred_far_bev_apart_and_equal_models_change_nothing():
    """Per-ring class models: a BEV exact near the ego and uninformative beyond 10 m fits a sharp near
    ring and a flat far one; with the same model in every ring the scores are those of one ring."""
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    batch = _batch(World(4), bev, map_grid, POSES)
    flat = dict(
        road=ClassModel(bands_m=(2.0, 5.0), probs=(0.5, 0.5, 0.5), marginal=0.5),
        building=ClassModel(bands_m=(0.0,), probs=(0.5, 0.5), marginal=0.5),
    )
    matcher = TemplateMatcher(bev, map_grid, 30.0, 30.0, rings_m=(10.0,), **flat)
    near = matcher.rings[0].bool()
    blurred = dict(
        batch, bev_target=torch.where(near, batch["bev_target"], torch.full_like(batch["bev_target"], 0.3))
    )
    fitted = fit_class_models(matcher, [blurred])
    road, building = fitted["road"], fitted["building"]
    assert road[0].probs[0] > 0.95 and road[0].probs[2] < 0.05
    assert all(abs(p - 0.3) < 0.02 for p in (*road[1].probs, *building[1].probs))

    one = TemplateMatcher(bev, map_grid, 30.0, 30.0, **EXACT)
    three = TemplateMatcher(bev, map_grid, 30.0, 30.0, rings_m=(8.0, 16.0), **EXACT)
    q1, q3 = one.map_probabilities(batch["map"][:, :2]), three.map_probabilities(batch["map"][:, :2])
    assert q3.shape[1] == 3
    s1, s3 = one.scores(batch["bev_target"], q1), three.scores(batch["bev_target"], q3)
    fin = torch.isfinite(s1)
    assert torch.equal(fin, torch.isfinite(s3))
    assert torch.allclose(s1[fin], s3[fin], rtol=1e-4, atol=1e-4 * float(s1[fin].abs().max()))
    with pytest.raises(InputError, match="range rings"):
        TemplateMatcher(bev, map_grid, 30.0, 30.0, rings_m=(8.0,), road=(EXACT["road"],) * 3)


def test_visible_range_ignores_the_bev_beyond_it():
    """``visible_m``: BEV pixels beyond it do not count (whatever they hold), nearer ones do."""
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    batch = _batch(World(4), bev, map_grid, POSES[:2])
    seen = TemplateMatcher(bev, map_grid, 30.0, 30.0, visible_m=20.0, **EXACT)
    q = seen.map_probabilities(batch["map"][:, :2])
    far = ~seen.rings[0].bool()
    assert far.any() and not far.all()
    noise = torch.rand(batch["bev_target"].shape, generator=torch.Generator().manual_seed(0))
    other = torch.where(far, noise, batch["bev_target"])
    a, b = seen.scores(batch["bev_target"], q), seen.scores(other, q)
    fin = torch.isfinite(a)
    assert torch.allclose(a[fin], b[fin], rtol=1e-5, atol=1e-4)
    everything = TemplateMatcher(bev, map_grid, 30.0, 30.0, **EXACT)
    c = everything.scores(other, everything.map_probabilities(batch["map"][:, :2]))
    assert not torch.allclose(a[fin], c[fin], rtol=1e-3)
    with pytest.raises(InputError, match="visible_m"):
        TemplateMatcher(bev, map_grid, 30.0, 30.0, visible_m=0.0)


def test_occlusion_ignores_what_the_cameras_cannot_see():
    """``occlusion``: the oracle's pixels hidden behind its buildings do not count, whatever they hold;
    the pixels seen do."""
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    batch = _batch(World(5), bev, map_grid, POSES[:2])
    batch["sensor2ego_trans"] = torch.tensor([[1.5, 0.5, 1.5], [0.0, 0.0, 1.6], [1.0, -0.5, 1.5]]).expand(
        2, -1, -1
    )
    occluded = TemplateMatcher(bev, map_grid, 30.0, 30.0, occlusion=True, **EXACT)
    seen = occluded.footprint(batch)
    hidden = ~seen[:, None].expand_as(batch["bev_target"])
    assert hidden.any() and seen.any()
    noise = torch.rand(batch["bev_target"].shape, generator=torch.Generator().manual_seed(0))
    other = {**batch, "bev_target": torch.where(hidden, noise, batch["bev_target"])}
    # The occluders are the buildings of bev_target: keep them, change everything hidden behind them.
    other["bev_target"][:, 1] = torch.where(
        hidden[:, 1], batch["bev_target"][:, 1], other["bev_target"][:, 1]
    )
    torch.testing.assert_close(occluded.footprint(other), seen)
    q = occluded.map_probabilities(batch["map"][:, :2])
    a = occluded.scores(batch["bev_target"], q, footprint=seen)
    b = occluded.scores(other["bev_target"], q, footprint=seen)
    fin = torch.isfinite(a)
    assert torch.allclose(a[fin], b[fin], rtol=1e-5, atol=1e-4)
    everything = TemplateMatcher(bev, map_grid, 30.0, 30.0, **EXACT)
    c = everything.scores(other["bev_target"], q)
    assert not torch.allclose(a[fin], c[fin], rtol=1e-3)
    # Class models fitted with occlusion count the pixels seen alone.
    assert fit_class_models(occluded, [other]) == fit_class_models(occluded, [batch])
    assert fit_class_models(everything, [other]) != fit_class_models(everything, [batch])
    out = occluded(other)  # the first pose is found from what is seen (the second is not, in this world)
    _check_found({"pose_tile": [out["pose_tile"][0][:1]]}, batch["pose_gt_tile"][:1], map_grid, 1.0)
    with pytest.raises(InputError, match="sensor2ego_trans"):
        occluded({k: v for k, v in batch.items() if k != "sensor2ego_trans"})
    with pytest.raises(InputError, match="occlusion"):
        TemplateMatcher(bev, map_grid, 30.0, 30.0, bev=torch.nn.Identity(), occlusion=True)


def test_posterior_nll_is_the_true_cells_log_softmax_and_its_gradient_finds_the_pose():
    """``posterior_nll`` (train.stage=search) is -log softmax(LLR / T) at the true pose's cell; a BEV
    learned by descending it alone, from one that shows another pose, makes the search find the truth."""
    bev, map_grid = GridSpec(64, 64, 0.5), GridSpec(96, 96, 1.0)
    matcher = TemplateMatcher(bev, map_grid, 10.0, 10.0, yaw_step_deg=2.0, **EXACT)
    poses = [(4.3, -6.6, 0.11), (-7.2, 2.7, -0.13)]
    world = World(2, extent_m=50.0)
    batch = _batch(world, bev, map_grid, poses)
    q = matcher.map_probabilities(batch["map"][:, :2])
    temperature = 7.0
    log_post = torch.log_softmax((matcher.scores(batch["bev_target"], q) / temperature).flatten(1), 1)
    idx, inside = matcher.cell_of(batch["pose_gt_tile"].double())
    assert inside.all()
    expected = -log_post.gather(1, idx[:, None]).mean()
    got = matcher.posterior_nll(batch["bev_target"], batch["map"], batch["pose_gt_tile"], temperature)
    torch.testing.assert_close(got, expected)

    # Start from the BEV of poses 5 m and 0.1 rad away: the search is fooled, then learns the truth.
    wrong = torch.stack(
        [
            world.bev(
                bev, torch.tensor(p, dtype=torch.float64) + torch.tensor([5.0, 0.0, 0.1], dtype=torch.float64)
            )
            for p in poses
        ]
    )
    logits = (wrong.float() * 6 - 3).requires_grad_(True)
    found = lambda: matcher(dict(batch, bev_target=torch.sigmoid(logits.detach())))["pose_tile"][0]  # noqa: E731
    assert (found()[:, :2] - batch["pose_gt_tile"][:, :2]).norm(dim=-1).min() > 3.0
    opt = torch.optim.Adam([logits], lr=0.3)
    for _ in range(40):
        opt.zero_grad()
        loss = matcher.posterior_nll(torch.sigmoid(logits), batch["map"], batch["pose_gt_tile"], temperature)
        assert torch.isfinite(loss)
        loss.backward()
        assert torch.isfinite(logits.grad).all()
        opt.step()
    _check_found({"pose_tile": [found()]}, batch["pose_gt_tile"], map_grid, 2.0)
    with pytest.raises(InputError, match="search_temperature"):
        matcher.posterior_nll(batch["bev_target"], batch["map"], batch["pose_gt_tile"], 0.0)


class _Avenue:
    """One straight road along the tile's forward axis and trees beside it at irregular places: with
    roads and buildings alone every position along it scores the same."""

    trees = torch.tensor([[-41.0, 6.5], [-27.5, -6.0], [-9.0, 7.0], [4.5, -6.5], [17.0, 6.0], [38.5, -7.0]])

    def masks(self, fl: torch.Tensor, line: bool) -> torch.Tensor:
        road = fl[:, 1].abs() <= (0.5 if line else 3.5)
        tree = (fl[:, None] - self.trees.double()).norm(dim=-1).min(1).values <= 1.5
        return torch.stack([road, torch.zeros_like(road), tree]).float()

    def tile(self, grid: GridSpec, rel: torch.Tensor | None = None, line: bool = False) -> torch.Tensor:
        fl = grid.pixel_to_metric(grid.pixel_centers(torch.float64)).reshape(-1, 2)
        return self.masks(fl if rel is None else SE2(rel).apply(fl), line).view(3, grid.height, grid.width)


def test_a_feature_class_places_the_car_along_a_road_that_roads_and_buildings_cannot():
    bev, map_grid = GridSpec(128, 128, 0.5), GridSpec(128, 128, 1.0)
    avenue, poses = _Avenue(), torch.tensor([[12.3, 0.0, 0.0], [-20.1, 0.0, 0.0], [5.7, 0.0, 0.0]])
    batch = {
        "map": avenue.tile(map_grid, line=True).expand(3, -1, -1, -1).float(),
        "bev_target": torch.stack([avenue.tile(bev, p.double()) for p in poses]).float(),
    }
    tree = ClassModel(bands_m=(1.5,), probs=(0.9, 0.02), marginal=0.05)
    with_trees = TemplateMatcher(bev, map_grid, 30.0, 5.0, features={"tree": tree}, **EXACT)
    assert with_trees.class_names == ("road", "building", "tree")
    found = with_trees(batch)["pose_tile"][0]
    assert (found[:, :2] - poses[:, :2]).norm(dim=-1).max() < map_grid.mpp
    two = {k: v[:, :2] for k, v in batch.items()}
    along = (
        TemplateMatcher(bev, map_grid, 30.0, 5.0, **EXACT)(two)["pose_tile"][0][:, 0] - poses[:, 0]
    ).abs()
    assert along.max() > 5.0  # ties along the road: the same position whatever the truth
    with pytest.raises(InputError, match=r"batch\['map'\] must be \[B, 3, 128, 128\]"):
        with_trees(two)
