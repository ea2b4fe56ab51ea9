"""d3fields.features: resize / ImageNet normalisation (RGB) / patch grid, with
a stand-in model in plain numpy; torch-dependent tests skip without torch."""

import numpy as np
import pytest

import d3fields
from d3fields import features as F


def patch_mean_model(x: np.ndarray) -> np.ndarray:
    """Stand-in for DINOv2: each patch token is the mean of its 14 × 14 patch
    of the preprocessed image, (1, h·w, 3), row-major patch order."""
    _, c, hh, ww = x.shape
    h, w = hh // 14, ww // 14
    patches = x[0].reshape(c, h, 14, w, 14).mean(axis=(2, 4))  # (3, h, w)
    return patches.reshape(c, h * w).T[None]


def test_patch_grid() -> None:
    assert F.patch_grid(480, 640) == (48, 64)
    assert F.patch_grid(5, 7) == (1, 1)
    assert F.patch_grid(480, 640, pixels_per_patch=14) == (34, 45)
    with pytest.raises(ValueError, match="pixels_per_patch"):
        F.patch_grid(10, 10, 0)


def test_normalise_in_rgb_order() -> None:
    red = np.zeros((2, 2, 3), np.uint8)
    red[..., 0] = 255
    x = F.normalize_imagenet(red)
    assert x.dtype == np.float32
    np.testing.assert_allclose(x[0, 0], [(1 - 0.485) / 0.229, -0.456 / 0.224, -0.406 / 0.225], rtol=1e-6)


def test_resize_identity_constant_and_ramp() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (7, 9, 3)).astype(np.uint8)
    np.testing.assert_array_equal(F.resize_bilinear(img, 7, 9), img.astype(np.float32))
    const = np.full((5, 6, 3), 17, np.uint8)
    np.testing.assert_allclose(F.resize_bilinear(const, 14, 28), 17.0)
    # A linear ramp in x stays linear under half-pixel-centre resampling
    # (away from the clamped border).
    ramp = np.tile(np.arange(10, dtype=np.float32)[None, :, None], (4, 1, 1))
    up = F.resize_bilinear(ramp, 4, 20)
    xs = (np.arange(20) + 0.5) * 10 / 20 - 0.5
    np.testing.assert_allclose(up[0, 1:-1, 0], xs[1:-1], atol=1e-5)
    # Downsampling by 2 averages neighbour pairs.
    down = F.resize_bilinear(ramp, 4, 5)
    np.testing.assert_allclose(down[0, :, 0], [0.5, 2.5, 4.5, 6.5, 8.5], atol=1e-5)


def test_preprocess_shape_dtype_layout() -> None:
    ext = F.DINOv2Extractor(patch_mean_model)
    img = np.zeros((60, 80, 3), np.uint8)
    img[..., 2] = 255  # pure blue
    x = ext.preprocess(img)
    assert x.shape == (1, 3, 6 * 14, 8 * 14) and x.dtype == np.float32 and x.flags.c_contiguous
    np.testing.assert_allclose(x[0, :, 0, 0], [-0.485 / 0.229, -0.456 / 0.224, (1 - 0.406) / 0.225], rtol=1e-6)


def test_extractor_patch_grid_order() -> None:
    """Left half red, right half blue, at 14 px per patch (so the resize is
    the identity): the grid's left columns are red, the right ones blue."""
    img = np.zeros((140, 140, 3), np.uint8)
    img[:, :70, 0] = 255
    img[:, 70:, 2] = 255
    ext = F.DINOv2Extractor(patch_mean_model, pixels_per_patch=14)
    np.testing.assert_array_equal(ext.preprocess(img)[0].transpose(1, 2, 0), F.normalize_imagenet(img))
    feats = ext(img)
    assert feats.shape == (10, 10, 3) and feats.dtype == np.float32
    red = np.array([(1 - 0.485) / 0.229, -0.456 / 0.224, -0.406 / 0.225])
    blue = np.array([-0.485 / 0.229, -0.456 / 0.224, (1 - 0.406) / 0.225])
    np.testing.assert_allclose(feats[:, :5], np.broadcast_to(red, (10, 5, 3)), rtol=1e-5)
    np.testing.assert_allclose(feats[:, 5:], np.broadcast_to(blue, (10, 5, 3)), rtol=1e-5)
    # At the default 10 px per patch the 60 × 80 image gives a 6 × 8 grid.
    assert F.DINOv2Extractor(patch_mean_model)(np.zeros((60, 80, 3), np.uint8)).shape == (6, 8, 3)


def test_tokens_to_grid_row_major() -> None:
    tokens = np.arange(12, dtype=np.float32).reshape(1, 12, 1)
    grid = F.tokens_to_grid(tokens, 3, 4)
    assert grid[1, 2, 0] == 1 * 4 + 2
    with pytest.raises(ValueError, match=r"patch tokens have shape \(11, 1\)"):
        F.tokens_to_grid(np.zeros((1, 11, 1)), 3, 4)


def test_image_checks() -> None:
    ext = F.DINOv2Extractor(patch_mean_model)
    with pytest.raises(TypeError, match=r"`image` has dtype float32, expected uint8"):
        ext(np.zeros((20, 20, 3), np.float32))
    with pytest.raises(ValueError, match=r"`image` has shape \(20, 20\), expected \(H, W, 3\)"):
        ext(np.zeros((20, 20), np.uint8))
    with pytest.raises(ValueError, match=r"`image` has shape \(20, 20, 4\)"):
        ext(np.zeros((20, 20, 4), np.uint8))


def test_features_feed_a_view() -> None:
    """The extractor's output is what View takes as `features`."""
    img = np.random.default_rng(1).integers(0, 256, (60, 80, 3)).astype(np.uint8)
    feats = F.DINOv2Extractor(patch_mean_model)(img)
    cam = d3fields.Camera(75.0, 75.0, 39.5, 29.5, 80, 60, np.eye(4))
    v = d3fields.View(cam, np.ones((60, 80)), feats, np.zeros((60, 80), np.uint16))
    assert v.grid_shape == (6, 8) and v.channels == 3
    extractor: F.FeatureExtractor = F.DINOv2Extractor(patch_mean_model)
    assert extractor(img).shape == (6, 8, 3)


def test_from_hub_needs_local_paths(tmp_path) -> None:
    pytest.importorskip("torch", reason="needs torch (pip install -r crates/d3fields-py/requirements-test.txt)")
    with pytest.raises(FileNotFoundError, match="repo_dir"):
        F.DINOv2Extractor.from_hub(tmp_path / "missing", tmp_path / "w.pth")
    with pytest.raises(FileNotFoundError, match="weights"):
        F.DINOv2Extractor.from_hub(tmp_path, tmp_path / "w.pth")


def test_from_hub_without_torch_raises_import_error(tmp_path, monkeypatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` now raises ImportError
    with pytest.raises(ImportError, match="needs torch"):
        F.DINOv2Extractor.from_hub(tmp_path, tmp_path / "w.pth")


def test_from_hub_with_a_stand_in_torch(tmp_path, monkeypatch) -> None:
    """from_hub's torch calls, against a stand-in `torch` module: the model
    comes from the local repo with pretrained=False (no download), the
    weights from the given file, and the patch tokens become the grid."""
    import contextlib
    import sys
    import types

    calls: dict = {}

    class Tensor:
        def __init__(self, a: np.ndarray) -> None:
            self.a = a

        def to(self, device: str) -> "Tensor":
            calls["device"] = device
            return self

        def float(self) -> "Tensor":
            return self

        def cpu(self) -> "Tensor":
            return self

        def numpy(self) -> np.ndarray:
            return self.a

    class Model:
        def load_state_dict(self, state: dict) -> None:
            calls["state"] = state

        def to(self, device: str) -> "Model":
            return self

        def eval(self) -> "Model":
            return self

        def forward_features(self, x: Tensor) -> dict:
            return {"x_norm_patchtokens": Tensor(patch_mean_model(x.a))}

    def hub_load(repo: str, name: str, source: str, pretrained: bool) -> Model:
        calls["hub"] = (repo, name, source, pretrained)
        return Model()

    torch = types.ModuleType("torch")
    torch.hub = types.SimpleNamespace(load=hub_load)  # type: ignore[attr-defined]
    torch.load = lambda path, map_location: {"weights": path}  # type: ignore[attr-defined]
    torch.from_numpy = Tensor  # type: ignore[attr-defined]
    torch.inference_mode = contextlib.nullcontext  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "torch", torch)

    weights = tmp_path / "dinov2_vits14_pretrain.pth"
    weights.write_bytes(b"")
    ext = F.DINOv2Extractor.from_hub(tmp_path, weights, name="dinov2_vits14", device="cpu")
    assert calls["hub"] == (str(tmp_path), "dinov2_vits14", "local", False)
    assert calls["state"] == {"weights": str(weights)}
    img = np.zeros((60, 80, 3), np.uint8)
    img[..., 0] = 255
    feats = ext(img)
    assert feats.shape == (6, 8, 3)
    np.testing.assert_allclose(feats[0, 0], [(1 - 0.485) / 0.229, -0.456 / 0.224, -0.406 / 0.225], rtol=1e-5)
