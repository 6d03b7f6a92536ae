"""The batch contract (holo.data.batch): shape checks and the one camera preprocessing path."""

import numpy as np
import pytest
import torch

from holo.data.augment import AugmentConfig
from holo.data.batch import INPUT_KEYS, SHAPES, TARGET_KEYS, camera_inputs, camera_transforms, check_batch
from holo.errors import InputError


def _batch(b=2, n=6, h=64, w=176, hm=128):
    return {
        "images": torch.zeros(b, n, 3, h, w),
        "intrinsics": torch.zeros(b, n, 3, 3),
        "sensor2ego_rot": torch.zeros(b, n, 3, 3),
        "sensor2ego_trans": torch.zeros(b, n, 3),
        "post_rot": torch.zeros(b, n, 3, 3),
        "post_trans": torch.zeros(b, n, 3),
        "map": torch.zeros(b, 2, hm, hm),
    }


def test_every_key_has_a_shape():
    assert set(INPUT_KEYS) | set(TARGET_KEYS) == set(SHAPES)


def test_check_batch_binds_sizes_and_names_the_key_that_disagrees():
    assert check_batch(_batch(), INPUT_KEYS, H=64, W=176) == {
        "B": 2,
        "N": 6,
        "H": 64,
        "W": 176,
        "Hm": 128,
        "Wm": 128,
        "C": 2,
    }
    with pytest.raises(
        InputError, match=r"batch\['images'\] must be \[B, N, 3, 128, 352\], got \[2, 6, 3, 64, 176\]"
    ):
        check_batch(_batch(), INPUT_KEYS, H=128, W=352)
    bad = _batch()
    bad["post_rot"] = torch.zeros(2, 5, 3, 3)
    with pytest.raises(
        InputError, match=r"batch\['post_rot'\].*got \[2, 5, 3, 3\] \(N = 6 in batch\['images'\]\)"
    ):
        check_batch(bad, INPUT_KEYS)
    bad = _batch()
    bad["map"] = torch.zeros(3, 2, 128, 128)
    with pytest.raises(InputError, match=r"B = 2 in batch\['images'\]"):
        check_batch(bad, INPUT_KEYS)
    with pytest.raises(InputError, match=r"batch\['bev_target'\] is missing"):
        check_batch(_batch(), ("map", "bev_target"))
    with pytest.raises(InputError, match=r"batch\['map'\] must be \[B, C, Hm, Wm\], got \[2, 128, 128\]"):
        check_batch({"map": torch.zeros(2, 128, 128)}, ("map",))


def test_camera_inputs_evaluation_transform_maps_original_pixels_to_network_pixels():
    rng = np.random.default_rng(0)
    h, w, out = 900, 1600, (64, 176)
    img = np.zeros((h, w, 3), np.uint8)
    img[440:460, 790:810] = 255  # a bright square around the centre pixel (800, 450)
    k = np.eye(3)[None].repeat(2, 0)
    s = camera_inputs([img, img], k, k, np.zeros((2, 3)), out)
    assert s["images"].shape == (2, 3, *out) and s["post_rot"].shape == (2, 3, 3)
    check_batch({key: v[None] for key, v in s.items()}, INPUT_KEYS[:-1], H=out[0], W=out[1])
    uv = (
        s["post_rot"][0].double() @ torch.tensor([800.0, 450.0, 1.0], dtype=torch.float64)
        + s["post_trans"][0].double()
    )
    bright = s["images"][0].mean(0)
    v, u = divmod(int(bright.argmax()), out[1])
    assert abs(u + 0.5 - uv[0]) <= 1.0 and abs(v + 0.5 - uv[1]) <= 1.0
    # The same transforms drawn from one generator are the ones applied.
    a = camera_transforms([(h, w)] * 2, out, AugmentConfig(), np.random.default_rng(3))
    b = camera_transforms([(h, w)] * 2, out, AugmentConfig(), np.random.default_rng(3))
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    t = camera_inputs([img, img], k, k, np.zeros((2, 3)), out, a)
    assert torch.allclose(t["post_rot"][:, :2, :2], torch.as_tensor(np.stack(a)[:, :, :2]).float())
    assert not np.array_equal(a[0], camera_transforms([(h, w)], out, AugmentConfig(), rng)[0])
