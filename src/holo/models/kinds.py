"""What a holo model offers besides ``forward(batch)``: the interface every entry point relies on.

Export, ``holo bench``, the sequence fusion and the CLI ask a model these questions instead of
probing its attributes, so a new model kind answers them in one place:

- ``bev_network()``: the network that gives its BEV from the cameras (None where the BEV is an input);
- ``exhaustive_search()``: the non-learned search it runs (a template matcher), if any;
- ``estimate_volume()``: the pose volume its final estimate is picked from, if it is picked from one
  (what sequential localization fuses);
- ``fusion_calibration``: the (temperature, floor) that turn that volume into a posterior;
- ``pick(scores)``: the final estimate's outputs from (e.g. restricted) scores of that volume;
- ``graph_kind()``: what its ONNX graph computes (``"poses"``, or ``"bev"`` with the search after it);
- ``latency_stages(batch)``: its stages as callables, for ``holo bench`` to time one by one.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import torch
from torch import nn

from holo.errors import InputError

if TYPE_CHECKING:
    from holo.models.bev import BEVPerception
    from holo.models.pose_volume import PoseVolume

#: (temperature, floor) of the fusion for a search's volume. The search's log-likelihood ratios sum
#: thousands of pixels as if independent, far too confident for a posterior (T and floor chosen on
#: 15 training drives at K = 8, docs/benchmark.md).
SEARCH_CALIBRATION = (100.0, -60.0)
#: The learned matcher's ``log_volume`` is trained as a log-probability (its floor chosen the same way).
LEARNED_CALIBRATION = (1.0, -20.0)


class LocalizationModel(nn.Module, metaclass=abc.ABCMeta):
    """Base of every model ``holo.models.build_model`` returns."""

    fusion_calibration: tuple[float, float] = SEARCH_CALIBRATION

    def bev_network(self) -> BEVPerception | None:
        """The camera (or oracle) BEV network, None for a model that matches the given BEV masks."""
        return None

    def exhaustive_search(self) -> PoseVolume | None:
        """The template matcher (``holo.models.template``) this model runs (itself, or a coarse
        stage), None if it runs none."""
        return None

    def estimate_volume(self) -> PoseVolume | None:
        """The pose volume the final estimate is the best candidate of (``pose_volume`` in the output)."""
        return None

    def pick(self, volume: torch.Tensor) -> dict[str, Any]:
        """The outputs of the final estimate (pose states, ``pose_volume``, ``confidence``, ...) picked
        from scores [B, n_yaw, 2r+1, 2r+1] of ``estimate_volume()``'s candidates, e.g. restricted to a
        smaller prior range."""
        raise InputError(f"{self.describe()}: its estimate is not picked from a pose volume")

    def graph_kind(self) -> str:
        """``"poses"``: an ONNX graph of this model computes the poses; ``"bev"``: its BEV logits, the
        search follows in PyTorch."""
        raise InputError(
            f"ONNX export supports HOLO, HOLO-CA and the template matcher, not {type(self).__name__}"
        )

    def latency_stages(self, batch: dict) -> dict[str, Callable[[], Any]]:
        """Each stage of one forward pass on ``batch`` as a callable, in order, and the whole model."""
        return {"whole model": lambda: self(batch)}

    @abc.abstractmethod
    def stage_names(self) -> list[str]:
        """What produced each entry of ``pose_tile`` in eval mode, in order."""

    @abc.abstractmethod
    def describe(self) -> str:
        """The stages that run, in words (e.g. 'camera BEV + exhaustive search')."""


class VolumeSource(Protocol):
    """What the sequence fusion needs of a model: a ``LocalizationModel`` or an ONNX graph's runner."""

    fusion_calibration: tuple[float, float]

    def estimate_volume(self) -> PoseVolume | None: ...
