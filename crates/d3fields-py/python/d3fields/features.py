"""Foundation-model features from Python.

A *feature extractor* is any callable ``image -> features`` that takes one
(H, W, 3) uint8 **RGB** image and returns an (h, w, C) float32 grid of
descriptors that tiles the image (h ≤ H, w ≤ W) — exactly what
:class:`d3fields.View` takes as ``features``. :class:`FeatureExtractor` is that
protocol.

:class:`DINOv2Extractor` does what the D³Fields reference code does around
DINOv2, with its colour-order bug fixed:

1. the patch grid is ``(H // pixels_per_patch, W // pixels_per_patch)`` (at
   least 1 × 1; :data:`PIXELS_PER_PATCH` = 10 as in the reference code);
2. the image is resized (bilinear, pixel centres aligned) to that grid times
   the 14-px patch size;
3. it is scaled to [0, 1] and normalised with the ImageNet mean and standard
   deviation in **RGB** order (the reference code reads images with OpenCV and
   feeds BGR by mistake);
4. the model's patch tokens, (1, h·w, C) in row-major patch order, are
   reshaped to the (h, w, C) patch grid.

Steps 1–4 are plain numpy (:func:`patch_grid`, :func:`resize_bilinear`,
:func:`normalize_imagenet`, :func:`tokens_to_grid`, :meth:`DINOv2Extractor.preprocess`)
so they run and are tested without torch. Only
:meth:`DINOv2Extractor.from_hub` needs torch: it loads the model with
``torch.hub.load(repo_dir, name, source="local", pretrained=False)`` and the
weights from a local file you give. Nothing is downloaded by this module.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Protocol, Tuple, Union

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FeatureExtractor",
    "DINOv2Extractor",
    "PATCH_SIZE",
    "PIXELS_PER_PATCH",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "check_image",
    "patch_grid",
    "resize_bilinear",
    "normalize_imagenet",
    "tokens_to_grid",
]

#: DINOv2's patch size, pixels.
PATCH_SIZE = 14
#: Image pixels per patch-grid cell (the reference code's; a 480 × 640 image
#: gives a 48 × 64 grid).
PIXELS_PER_PATCH = 10
#: ImageNet channel means, **RGB** order, for images scaled to [0, 1].
IMAGENET_MEAN = (0.485, 0.456, 0.406)
#: ImageNet channel standard deviations, **RGB** order.
IMAGENET_STD = (0.229, 0.224, 0.225)


class FeatureExtractor(Protocol):
    """A callable: (H, W, 3) uint8 RGB image -> (h, w, C) float32 features."""

    def __call__(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Features of one RGB image, on a grid that tiles it."""
        ...


#: A model's forward pass on a preprocessed batch: (1, 3, h·14, w·14)
#: float32 -> (1, h·w, C) patch tokens (any array-like).
Forward = Callable[[NDArray[np.float32]], Any]


def check_image(image: Any, argument: str = "image") -> NDArray[np.uint8]:
    """``image`` as an (H, W, 3) uint8 array, or ``TypeError``/``ValueError``
    naming ``argument``, the expected and the actual shape or dtype."""
    array = np.asarray(image)
    if array.dtype != np.uint8:
        raise TypeError(f"`{argument}` has dtype {array.dtype}, expected uint8 (an RGB image)")
    if array.ndim != 3 or array.shape[2] != 3 or array.shape[0] == 0 or array.shape[1] == 0:
        raise ValueError(f"`{argument}` has shape {array.shape}, expected (H, W, 3)")
    return array


def patch_grid(height: int, width: int, pixels_per_patch: int = PIXELS_PER_PATCH) -> Tuple[int, int]:
    """The patch grid (h, w) = (H // pixels_per_patch, W // pixels_per_patch),
    each at least 1, for an H × W image."""
    if pixels_per_patch < 1:
        raise ValueError(f"`pixels_per_patch` must be ≥ 1, got {pixels_per_patch}")
    return max(1, height // pixels_per_patch), max(1, width // pixels_per_patch)


def resize_bilinear(image: NDArray[Any], height: int, width: int) -> NDArray[np.float32]:
    """Bilinear resize of an (H, W, C) image to (height, width, C) float32.

    Pixel centres are aligned (``align_corners=False``): output pixel i samples
    input coordinate ``(i + 0.5) · H / height − 0.5``, clamped to the image.
    No antialiasing.
    """
    src = np.asarray(image, dtype=np.float32)
    if src.ndim != 3:
        raise ValueError(f"`image` has shape {src.shape}, expected (H, W, C)")

    def axis(n_out: int, n_in: int) -> Tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float32]]:
        c = (np.arange(n_out, dtype=np.float64) + 0.5) * (n_in / n_out) - 0.5
        c = np.clip(c, 0.0, n_in - 1)
        lo = np.floor(c).astype(np.intp)
        hi = np.minimum(lo + 1, n_in - 1)
        return lo, hi, (c - lo).astype(np.float32)

    y0, y1, fy = axis(height, src.shape[0])
    x0, x1, fx = axis(width, src.shape[1])
    rows = src[y0] * (1.0 - fy)[:, None, None] + src[y1] * fy[:, None, None]
    out = rows[:, x0] * (1.0 - fx)[None, :, None] + rows[:, x1] * fx[None, :, None]
    return np.ascontiguousarray(out, dtype=np.float32)


def normalize_imagenet(image: NDArray[Any]) -> NDArray[np.float32]:
    """An (H, W, 3) RGB image in [0, 255] to ImageNet-normalised float32
    ``(x / 255 − mean) / std``, channels in RGB order."""
    x = np.asarray(image, dtype=np.float32) / np.float32(255.0)
    mean = np.asarray(IMAGENET_MEAN, dtype=np.float32)
    std = np.asarray(IMAGENET_STD, dtype=np.float32)
    return ((x - mean) / std).astype(np.float32)


def tokens_to_grid(tokens: Any, rows: int, cols: int) -> NDArray[np.float32]:
    """Patch tokens (1, rows·cols, C) or (rows·cols, C), row-major patch order,
    as the (rows, cols, C) float32 patch grid."""
    t = np.asarray(tokens, dtype=np.float32)
    if t.ndim == 3 and t.shape[0] == 1:
        t = t[0]
    if t.ndim != 2 or t.shape[0] != rows * cols:
        raise ValueError(f"patch tokens have shape {t.shape}, expected (1, {rows * cols}, C) for a {rows} × {cols} patch grid")
    return np.ascontiguousarray(t.reshape(rows, cols, t.shape[1]))


class DINOv2Extractor:
    """DINOv2 patch features of an RGB image (a :class:`FeatureExtractor`).

    ``DINOv2Extractor(forward, pixels_per_patch=PIXELS_PER_PATCH, patch_size=PATCH_SIZE)`` wraps a
    forward pass ``(1, 3, h·14, w·14) float32 -> (1, h·w, C) patch tokens``;
    use :meth:`from_hub` for a real DINOv2 model (needs torch). Calling it on
    an (H, W, 3) uint8 RGB image returns (h, w, C) float32 with
    ``(h, w) = patch_grid(H, W, pixels_per_patch)``.
    """

    def __init__(self, forward: Forward, pixels_per_patch: int = PIXELS_PER_PATCH, patch_size: int = PATCH_SIZE) -> None:
        if patch_size < 1:
            raise ValueError(f"`patch_size` must be ≥ 1, got {patch_size}")
        patch_grid(1, 1, pixels_per_patch)  # validates pixels_per_patch
        self.forward = forward
        self.pixels_per_patch = pixels_per_patch
        self.patch_size = patch_size

    def grid(self, height: int, width: int) -> Tuple[int, int]:
        """The (h, w) patch grid for an H × W image."""
        return patch_grid(height, width, self.pixels_per_patch)

    def preprocess(self, image: Any) -> NDArray[np.float32]:
        """(H, W, 3) uint8 RGB -> (1, 3, h·14, w·14) float32, resized and
        ImageNet-normalised in RGB order (channels first, as torch wants)."""
        rgb = check_image(image)
        h, w = self.grid(rgb.shape[0], rgb.shape[1])
        resized = resize_bilinear(rgb, h * self.patch_size, w * self.patch_size)
        x = normalize_imagenet(resized)
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None])

    def __call__(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """(h, w, C) float32 patch features of one (H, W, 3) uint8 RGB image."""
        x = self.preprocess(image)
        h, w = x.shape[2] // self.patch_size, x.shape[3] // self.patch_size
        return tokens_to_grid(self.forward(x), h, w)

    @classmethod
    def from_hub(
        cls,
        repo_dir: Union[str, "os.PathLike[str]"],
        weights: Union[str, "os.PathLike[str]"],
        name: str = "dinov2_vits14",
        device: str = "cpu",
        pixels_per_patch: int = PIXELS_PER_PATCH,
    ) -> "DINOv2Extractor":
        """A DINOv2 model from a local clone of the DINOv2 repository
        (``repo_dir``, with its ``hubconf.py``) and a local weights file
        (``weights``, a state dict such as ``dinov2_vits14_pretrain.pth``).

        Loads with ``torch.hub.load(repo_dir, name, source="local",
        pretrained=False)`` and ``load_state_dict(torch.load(weights))``:
        nothing is downloaded. Raises ``ImportError`` if torch is missing and
        ``FileNotFoundError`` if a path does not exist.
        """
        try:
            import torch  # type: ignore[import-not-found, unused-ignore]
        except ImportError as e:  # pragma: no cover - depends on the machine
            raise ImportError("DINOv2Extractor.from_hub needs torch (pip install torch)") from e
        repo = os.fspath(repo_dir)
        path = os.fspath(weights)
        if not os.path.isdir(repo):
            raise FileNotFoundError(f"`repo_dir`: {repo!r} is not a directory (a local DINOv2 repository)")
        if not os.path.isfile(path):
            raise FileNotFoundError(f"`weights`: {path!r} is not a file")
        model = torch.hub.load(repo, name, source="local", pretrained=False)
        model.load_state_dict(torch.load(path, map_location="cpu"))
        model = model.to(device).eval()

        def forward(x: NDArray[np.float32]) -> NDArray[np.float32]:
            with torch.inference_mode():
                out = model.forward_features(torch.from_numpy(x).to(device))
            tokens: NDArray[np.float32] = out["x_norm_patchtokens"].float().cpu().numpy()
            return tokens

        return cls(forward, pixels_per_patch=pixels_per_patch)


