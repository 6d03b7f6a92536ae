import pytest
import torch

from holo.errors import InputError
from holo.models.map_encoder import MapEncoder

# torchvision.models.vgg16().features: conv layers at these indices, max pools at the others' ends.
TORCHVISION_VGG16_CONVS = [0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28]
TORCHVISION_VGG16_WIDTHS = [64, 64, 128, 128, 256, 256, 256, 512, 512, 512, 512, 512, 512]


def torchvision_like_vgg16_state() -> dict[str, torch.Tensor]:
    state, ch = {}, 3
    for i, w in zip(TORCHVISION_VGG16_CONVS, TORCHVISION_VGG16_WIDTHS, strict=True):
        state[f"features.{i}.weight"] = torch.randn(w, ch, 3, 3)
        state[f"features.{i}.bias"] = torch.randn(w)
        ch = w
    state["classifier.0.weight"] = torch.randn(4, 25088)
    return state


def test_layer_names_and_shapes_follow_torchvision_vgg16():
    enc = MapEncoder(16, embed_dim=8, vgg_blocks=5)
    convs = [i for i, m in enumerate(enc.features) if isinstance(m, torch.nn.Conv2d)]
    pools = [i for i, m in enumerate(enc.features) if isinstance(m, torch.nn.MaxPool2d)]
    assert convs == TORCHVISION_VGG16_CONVS and pools == [4, 9, 16, 23]
    ref = torchvision_like_vgg16_state()
    for name, tensor in enc.features.state_dict().items():
        if name != "0.weight":
            assert tensor.shape == ref["features." + name].shape


def test_vgg16_weights_load_from_a_file_except_the_rgb_stem(tmp_path):
    ref = torchvision_like_vgg16_state()
    torch.save(ref, tmp_path / "vgg16.pth")
    enc = MapEncoder(16, embed_dim=8, vgg_blocks=3, weights=str(tmp_path / "vgg16.pth"))
    torch.testing.assert_close(enc.features[12].weight, ref["features.12.weight"])
    torch.testing.assert_close(enc.features[0].bias, ref["features.0.bias"])
    assert enc.features[0].weight.shape == (64, 16, 3, 3)  # 2N embedding channels, not RGB
    with pytest.raises(InputError, match=r"model\.map_encoder"):
        MapEncoder(16, weights=str(tmp_path / "absent.pth"))


def test_embedding_is_a_per_class_lookup_and_output_keeps_the_grid():
    enc = MapEncoder(12, embed_dim=4, vgg_blocks=3, decoder_dim=16)
    raster = (torch.rand(2, 2, 48, 80) > 0.5).float()
    x = enc.embed(raster)
    assert x.shape == (2, 8, 48, 80)
    for c in range(2):
        on = raster[:, c].bool()
        expected = torch.where(
            on[:, None], enc.embedding[c, 1][None, :, None, None], enc.embedding[c, 0][None, :, None, None]
        )
        torch.testing.assert_close(x[:, 4 * c : 4 * c + 4], expected)
    phi, logits = enc(raster)
    assert phi.shape == (2, 12, 48, 80) and logits.shape == (2, 2, 48, 80)
