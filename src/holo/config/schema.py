"""The config schema: every key a holo config can hold, its type and its default, stated once.

The defaults are the paper's nuScenes recipe (HOLO-paper.tex Sec. 4.2, the authors' public config via
facts.md); a YAML in ``configs/`` states only what it changes. Keys are explained in docs/model.md
(model, loss), docs/data.md (data) and docs/training.md (train).

Values that follow another one are interpolations, resolved when a config is saved with a checkpoint
(so a checkpoint keeps the value it was trained with): the pose head's output units follow the prior's
range (``data.noise_m``, ``data.noise_deg``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from omegaconf import II, OmegaConf


def _deg2rad(deg: float) -> float:
    return math.radians(float(deg))


OmegaConf.register_resolver("holo.deg2rad", _deg2rad, replace=True)
OmegaConf.register_resolver("holo.len", len, replace=True)


@dataclass
class GridExtent:
    """A metric grid: extent in metres and resolution in metres per pixel."""

    height_m: float = 64.0
    width_m: float = 64.0
    mpp: float = 0.25


@dataclass
class GridSection:
    """The BEV grid (centred on the ego) and the map tile (centred on the noisy prior)."""

    bev: GridExtent = field(default_factory=GridExtent)  # 256 x 256 px
    map: GridExtent = field(default_factory=lambda: GridExtent(128.0, 128.0, 0.5))  # 256 x 256 px


@dataclass
class AugmentSection:
    """Training-time image augmentation (the authors' data_aug_conf)."""

    resize_lim: list[float] = field(default_factory=lambda: [0.877, 1.023])
    bot_pct_lim: list[float] = field(default_factory=lambda: [0.0, 0.22])
    rot_lim_deg: list[float] = field(default_factory=lambda: [-5.4, 5.4])
    flip: bool = True


@dataclass
class MapSection:
    """The map's classes (``holo.osm.classes``): the channels of the map tile, of its segmentation
    target and of the BEV target, in this order. The paper's map is ``[road, building]``; further
    classes follow them (docs/osm.md)."""

    classes: list[str] = field(default_factory=lambda: ["road", "building"])


@dataclass
class DataSection:
    """The dataset, its cameras and splits, the prior perturbation and the BEV targets (docs/data.md)."""

    dataset: str = "nuscenes"
    dataroot: str | None = None  # must be given (config or command line) to read data
    version: str | None = None  # null: the one v1.0-* table folder of the dataroot
    osm_dir: str | None = None  # real nuScenes: <location>.osm.pbf files; AV2: <CITY>.osm.pbf
    cameras: list[str] | None = None  # null: the dataset's (nuScenes CAM_* x 6, AV2 ring cameras x 7)
    keyframe_hz: float | None = 2.0  # AV2 only: keyframe rate picked from the 20 Hz images (null: all)
    cache_dir: str | None = None  # null: DATAROOT/holo/cache, or a user cache when it is read-only
    train_split: str = "train"
    val_split: str = "val"
    # More dataroots of the same dataset kind whose training splits join data.dataroot's (synthetic
    # drives rendered with other seeds in the same training area, or of other worlds: procedural
    # presets, other cities); their other splits are not read.
    extra_train_roots: list[str] = field(default_factory=list)
    image_size: list[int] = field(default_factory=lambda: [128, 352])  # H, W after resizing
    n_cameras: int = 6
    train_cameras: int = 5  # cameras kept per training sample (one dropped at random)
    noise_m: float = 30.0  # prior perturbation, uniform in +-noise_m per axis
    noise_deg: float = 30.0  # and +-noise_deg
    prior_scope: str = "sample"  # evaluation priors: an error per keyframe, or per drive ("scene")
    bev_target: str = "hd_drivable"  # HOLO-drivable; osm_road for HOLO-road
    road_width_m: float = 5.0  # width of OSM road bands in the osm_road target
    sdmap_drift: str = "corrected"  # the dataset's constant SD-map drift subtracted (uncorrected: kept)
    bev_buildings: str = "auto"  # BEV building target: truth (the synthetic world) | sdmap | auto
    on_error: str = "raise"  # raise | skip unreadable samples
    augment: AugmentSection = field(default_factory=AugmentSection)


@dataclass
class ImageBackboneSection:
    """The image backbone of LSS BEV perception."""

    name: str = "efficientnet-b0"  # or efficientnet-lite0
    channels: int = 512  # width of the fused camera feature
    weights: str | None = (
        None  # a local state-dict file, "packaged" (lite0), "imagenet" (download b0), or null
    )
    stride: int = 16  # of the camera feature (the paper's 16) or 8 (holo's: 4x the frustum rays)


@dataclass
class LiftSection:
    """The camera frustum lifted to the BEV (LSS): depth bins and the vertical extent."""

    depth: list[float] = field(
        default_factory=lambda: [4.0, 27.0, 1.0]
    )  # metres: start, stop, step (23 bins)
    z_range: list[float] = field(
        default_factory=lambda: [-10.0, 10.0]
    )  # one vertical cell (the authors' zbound)
    context_dim: int = 64


@dataclass
class BevEncoderSection:
    """The BEV encoder (ResNet-18 stem and stages 1-3, LSS-style upsampling)."""

    width: int = 64  # ResNet-18 stem width


@dataclass
class MapEncoderSection:
    """The OSM map encoder: per-class embeddings into a VGG16 U-Net."""

    embed_dim: int = 16  # N: a learnable embedding per class -> 2N input channels
    vgg_blocks: int = 5  # VGG16 stages used
    decoder_dim: int = 128
    weights: str | None = None  # a local torchvision VGG16 state-dict file, or null


@dataclass
class SearchReadoutSection:
    """``model.estimator.readout: search``: the pose candidates scored from the correlation lookup."""

    yaw_span_deg: float = 30.0  # yaw offsets searched at the first iteration: +-span
    yaw_steps: int = 9  # odd: the current yaw is a candidate
    decay: float = 0.5  # each iteration's window (translation steps and yaw span) this times the last
    min_scale: float = 0.0625  # and never below this fraction of the first


@dataclass
class EstimatorSection:
    """HOLO's homography-guided estimator: correlation, lookup and the iterated head."""

    head: str = "homography"  # homography | pose (the paper's head ablation)
    iterations: int = 6
    corr_dim: int = 128  # D of F_bev and F_map
    encoder_width: int = 64
    radius: int = 4  # (2r+1)^2 = 81 samples per level, as IHN / HC-Net
    levels: int = 2  # the correlation and its 2x average-pooled level
    decoder_width: int = 128
    translation_scale_m: float = II("data.noise_m")  # pose head only: output units
    yaw_scale_rad: float = "${holo.deg2rad:${data.noise_deg}}"  # type: ignore[assignment]
    encoder_norm: str = "instance"  # the correlation encoder's norm (one encoder for BEV and map)
    detach_lookup: bool = True  # lookup coordinates carry no gradient between iterations
    readout: str = "regression"  # regression (the paper's 4-corner CNN) | search (holo's local search)
    search: SearchReadoutSection = field(default_factory=SearchReadoutSection)


@dataclass
class CrossAttentionSection:
    """HOLO-CA (paper appendix A): attention fusion in place of correlation."""

    patch: int = 4  # 4x4 patch embedding, stride 4
    embed_dim: int = 256
    token_dim: int = 96  # query/key/value width
    layers: int = 3  # self- then cross-attention, this many times
    heads: int = 1
    warp: bool = True  # re-warp Phi_bev by the estimate between iterations


@dataclass
class ClassModelSection:
    """P(BEV class | distance to the map's class pixels): ``probs`` has one value per band and one beyond
    them; per range ring, ``probs`` holds a row and ``marginal`` a value per ring."""

    bands_m: list[float] = field(default_factory=lambda: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    probs: Any = field(default_factory=lambda: [0.99, 0.917, 0.682, 0.267, 0.079, 0.02, 0.01])
    marginal: Any = 0.18


def _building() -> ClassModelSection:
    return ClassModelSection([0.0, 1.0, 3.0], [0.974, 0.254, 0.032, 0.069], 0.358)


def _point() -> ClassModelSection:
    return ClassModelSection([0.5, 1.5, 3.0], [0.8, 0.4, 0.1, 0.02], 0.03)


def _line() -> ClassModelSection:
    return ClassModelSection([0.5, 1.5, 3.0], [0.8, 0.4, 0.1, 0.02], 0.05)


def _area() -> ClassModelSection:
    return ClassModelSection([0.0, 1.0, 3.0], [0.9, 0.3, 0.05, 0.02], 0.1)


@dataclass
class SearchSection:
    """The exhaustive search of BEV class probabilities against the SD-map tile (holo.models.template).
    The default class models were fitted at the true poses of every 7th training sample of synthetic
    Helsinki: HD drivable area against distance to the SD map's road centre lines, true buildings
    against the SD map's (which miss 10 % and carry drift and jitter); ``holo fit-coarse`` refits them
    to a camera model's own BEV."""

    road: ClassModelSection = field(default_factory=ClassModelSection)
    building: ClassModelSection = field(default_factory=_building)
    # The feature classes' (used where ``map.classes`` names them): rough starting values by
    # geometry, for ``holo fit-coarse`` to refit.
    footway: ClassModelSection = field(default_factory=_line)
    crossing: ClassModelSection = field(default_factory=_point)
    parking: ClassModelSection = field(default_factory=_area)
    green: ClassModelSection = field(default_factory=_area)
    barrier: ClassModelSection = field(default_factory=_line)
    tree: ClassModelSection = field(default_factory=_point)
    pole: ClassModelSection = field(default_factory=_point)
    rings_m: list[float] = field(default_factory=list)  # range rings with their own class models
    yaw_step_deg: float = 1.0
    yaw_margin_deg: float = 3.0  # searched beyond the prior's yaw range
    # Beyond the prior's translation range: 1 m keeps the truth's nearest cell of a 1 m map a candidate.
    translation_margin_m: float = 1.0
    support: str = "box"  # box: world offsets within ±noise_m per axis (holo's priors); disk: any heading
    yaw_chunk: int = 16  # yaws correlated at once (memory)
    visible_m: float | None = None  # BEV pixels farther from the ego are unknown (null: all seen)


@dataclass
class TemplateSection(SearchSection):
    """``model.name: template``: the search alone, on oracle BEV or a camera checkpoint's BEV."""

    bev_checkpoint: str | None = None  # a camera holo checkpoint for model.bev_input=camera
    # Oracle BEV only: pixels that no camera sees past the buildings are unknown (holo.geometry.visibility).
    occlusion: bool = False


@dataclass
class CoarseSection(SearchSection):
    """Coarse-to-fine HOLO (holo's own): the search picks the starting pose of HOLO's iterations."""

    enabled: bool = False
    refine_iterations: int | None = None  # iterations after the search (null: all; 0: the search alone)
    # The search's LLR, times this weight, added to the refining iterations' candidate logits (search
    # readout): the refinement weighs HOLO's correlation against the search's evidence (0: HOLO's alone).
    refine_search_weight: float = 0.0


@dataclass
class OrienterNetSection:
    """``model.name: orienternet``: learned exhaustive matching over a pose volume."""

    yaw_step_deg: float = 2.0
    yaw_margin_deg: float = 3.0
    translation_margin_m: float = 1.0
    support: str = "box"  # as model.template.support
    yaw_chunk: int = 16
    match_dim: int = 8
    temperature: float = 10.0


@dataclass
class ModelSection:
    """Which model (``name``) and the sizes of its parts; sections of other models are unused."""

    name: str = "holo"  # holo | holo_ca | orienternet | template
    bev_input: str = "camera"  # camera | oracle (ground-truth BEV masks in place of camera features)
    feature_dim: int = 64  # C of Phi_bev and Phi_map
    n_classes: int = "${holo.len:${map.classes}}"  # type: ignore[assignment]  # one per map class
    image_backbone: ImageBackboneSection = field(default_factory=ImageBackboneSection)
    lift: LiftSection = field(default_factory=LiftSection)
    bev_encoder: BevEncoderSection = field(default_factory=BevEncoderSection)
    map_encoder: MapEncoderSection = field(default_factory=MapEncoderSection)
    estimator: EstimatorSection = field(default_factory=EstimatorSection)
    ca: CrossAttentionSection = field(default_factory=CrossAttentionSection)
    coarse: CoarseSection = field(default_factory=CoarseSection)
    template: TemplateSection = field(default_factory=TemplateSection)
    orienternet: OrienterNetSection = field(default_factory=OrienterNetSection)


@dataclass
class LossSection:
    """Paper Eq. 9-10: weighted BCE on the BEV and map, gamma-weighted pose terms per iteration."""

    lambda_sem: float = 1000.0
    lambda_trans: float = 1.0
    lambda_ori: float = 10.0  # on the yaw error in degrees, as the authors' loss
    gamma: float = 0.85  # weight decay of earlier iterations
    pos_weight: float = 2.13  # BCE positive weight
    # per map class (e.g. {pole: 35}): rare classes weighed up; a class not named takes pos_weight
    class_pos_weight: dict[str, float] = field(default_factory=dict)
    translation_norm: str = "squared"  # paper Eq. 9: ||t_hat - t||_2^2; or euclidean
    semantic_terms: list[str] = field(
        default_factory=lambda: ["bev", "map"]
    )  # BCE terms (the paper's ablation drops map, then both)
    lambda_corner: float = 0.0  # holo's addition: IHN's corner loss in map pixels (0: the paper's loss)
    # readout=search: the NLL of the candidates next to the true pose, per iteration (gamma-weighted)
    lambda_readout: float = 100.0
    lambda_nll: float = 100.0  # orienternet: the pose volume's negative log-likelihood
    # train.stage=search: the camera BEV trained through the exhaustive search (holo's addition)
    lambda_search: float = 30.0  # weight of the search posterior's NLL of the true pose
    search_temperature: float = 30.0  # posterior softmax(LLR / T): T near calibration on training data


@dataclass
class TrainSection:
    """The optimiser, schedule and Lightning trainer settings (docs/training.md)."""

    batch_size: int = 16
    steps: int = 180000
    optimizer: str = "adamw"
    lr: float = 3.5e-4
    weight_decay: float = 5.0e-4
    scheduler: str = "onecycle"  # onecycle | constant
    pct_start: float = 0.05
    anneal_strategy: str = "linear"
    cycle_momentum: bool = False  # the authors turn OneCycle's momentum cycling off
    grad_clip: float = 1.0
    accumulate: int = 1
    num_workers: int = 0
    val_every: int = 1000
    limit_val_batches: Any = 1.0  # a fraction (float) or a number of batches (int), as Lightning's
    ckpt_every: int = 1000
    log_every: int = 10
    accelerator: str = "auto"
    devices: Any = 1  # as Lightning's: a count, a list of indices or "auto"
    num_nodes: int = 1
    strategy: str = "auto"  # auto: DDP when several devices or nodes
    precision: str = "32-true"
    deterministic: bool = False
    threads: int | None = None  # torch intra-op threads (null: torch's default)
    init_checkpoint: str | None = None  # start from another run's weights (not its optimizer state)
    init_modules: list[str] | None = None  # only these submodules of it (null: all)
    init_new: list[str] = field(default_factory=list)  # weight-name prefixes it may lack (kept as built)
    stage: str = "full"  # bev: camera BEV segmentation alone; search: that plus the search's pose NLL
    freeze: list[str] = field(default_factory=list)  # sub-modules kept fixed (no gradient, eval mode)


@dataclass
class SequenceSection:
    """Sequential localization in evaluation (``holo.inference.sequence``, holo's addition): each
    keyframe's search fused with the last ``frames`` keyframes of its drive (and offline with the next
    ``future`` ones), carried by odometry simulated from the ego poses (``holo.data.odometry``). 0
    frames and 0 future: every keyframe alone."""

    frames: int = 0
    future: int = 0  # offline smoothing: also the next keyframes of the drive (each estimate waits)
    # Each keyframe's posterior is softmax(scores / temperature); a past keyframe contributes no less
    # than the floor (nats). Unset: the model's (holo.inference.sequence.calibration; the search's
    # 100 / -60, the learned matcher's 1 / -20).
    temperature: float | None = None
    floor: float | None = None
    # Systematic error (m, along / across the heading) that no posterior spread shows and fusion does
    # not average out (a biased BEV): position_std_m = sqrt(posterior std^2 + floor^2). holo eval prints
    # the floor that makes 2 std hold 95 % of the errors; fit it on training drives.
    spread_floor_m: list[float] = field(default_factory=lambda: [0.0, 0.0])
    # Neighbouring keyframes' evidence is correlated: the fused log-posterior of n keyframes is divided by
    # 1 + correlation (n - 1), which widens its spread and leaves the estimate (holo.inference.sequence).
    correlation: float = 0.0
    odometry_noise_pct: float = 0.0  # odometry error per axis, % of each increment's length
    odometry_noise_deg: float = 0.0  # and yaw error per increment
    odometry_scale_pct: float = 0.0  # per-drive wheel-scale error (std, % of every translation)
    odometry_drift_deg_per_100m: float = 0.0  # per-drive heading drift (std, degrees per 100 m driven)


@dataclass
class HoloConfig:
    """A whole experiment."""

    seed: int = 0
    grid: GridSection = field(default_factory=GridSection)
    map: MapSection = field(default_factory=MapSection)
    data: DataSection = field(default_factory=DataSection)
    model: ModelSection = field(default_factory=ModelSection)
    loss: LossSection = field(default_factory=LossSection)
    train: TrainSection = field(default_factory=TrainSection)
    sequence: SequenceSection = field(default_factory=SequenceSection)
