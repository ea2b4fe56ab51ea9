"""The paper's perception from Python: DINOv2 descriptors, and instance masks
from Grounding DINO (text prompts → boxes) and SAM (boxes → masks), through
the ``transformers`` library.

Install the extra: ``pip install "d3fields[models]"`` (torch, transformers,
pillow). torch and transformers are imported only when a model is loaded or
run; nothing here downloads anything: every model comes from a local folder
(``save_pretrained`` output, or a hub snapshot you copied) and is opened with
``local_files_only=True``.

* :class:`Dinov2Features` — ``Dinov2Model`` patch tokens as the (h, w, C)
  grid a :class:`d3fields.View` takes, with the preprocessing of
  :class:`d3fields.features.DINOv2Extractor` (patch grid of
  ``pixels_per_patch`` pixels, bilinear resize, ImageNet normalisation in
  RGB); all views of a frame in one batched forward pass
  (:meth:`Dinov2Features.frame`); an optional projection to k channels
  (a :class:`d3fields.Pca` or a (k, C) matrix) applied before the tokens leave
  torch.
* :class:`GroundedSam` — ``GroundingDinoForObjectDetection`` + ``SamModel``:
  :meth:`GroundedSam.segment` turns an RGB image and text prompts into an
  (H, W) int32 label image (0 = background) with, per label, its prompt,
  box and score (:class:`Segmentation`). Overlapping masks are resolved by
  score (a pixel goes to the highest-scoring mask that covers it); masks left
  with fewer than ``min_area_px`` pixels are dropped.
* :class:`Perception` — both together for the loaders: its ``features`` and
  ``labels`` callbacks (and ``num_instances``) go to
  :func:`d3fields.load_reference_frame`, :meth:`d3fields.Ros2Bag.frames` or
  :class:`d3fields.View`; :meth:`Perception.associate` merges the per-view ids
  into scene instances with :func:`d3fields.associate` (voxel IoU, one class
  per prompt); :meth:`Perception.views` does all of it for views you already
  have, with one batched DINOv2 pass per frame; :meth:`Perception.goal`
  turns a goal image (RGB and its camera) into what
  :class:`d3fields.Controller` takes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._core import Camera, GoalImage, Pca, View, associate, color_features
from .features import PIXELS_PER_PATCH, DINOv2Extractor, check_image, tokens_to_grid

__all__ = [
    "BOX_THRESHOLD",
    "TEXT_THRESHOLD",
    "MIN_AREA_PX",
    "MAX_INSTANCES",
    "Dinov2Features",
    "Detections",
    "Segmentation",
    "GroundedSam",
    "Perception",
    "labels_from_masks",
]

#: Grounding DINO box score threshold (Grounded-SAM's default).
BOX_THRESHOLD = 0.35
#: Grounding DINO text-token threshold (Grounded-SAM's default).
TEXT_THRESHOLD = 0.25
#: Masks with fewer pixels than this, after overlaps are resolved, are dropped.
MIN_AREA_PX = 64
#: At most this many instances per view (the best-scoring boxes are kept).
MAX_INSTANCES = 15

_PathLike = Union[str, "os.PathLike[str]"]
_INSTALL = 'pip install "d3fields[models]"'


def _torch() -> Any:
    try:
        import torch  # type: ignore[import-not-found, unused-ignore]
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise ImportError(f"d3fields.models needs torch and transformers ({_INSTALL})") from e
    return torch


def _transformers() -> Any:
    _torch()
    try:
        import transformers  # type: ignore[import-not-found, unused-ignore]
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise ImportError(f"d3fields.models needs torch and transformers ({_INSTALL})") from e
    return transformers


def _model_folder(path: _PathLike, argument: str, model_type: str, what: str) -> str:
    """The folder as a string, after checking it holds a transformers config
    of ``model_type``; errors name ``argument`` and the folder."""
    folder = os.fspath(path)
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"`{argument}`: {folder!r} is not a directory (a {what} folder saved with save_pretrained)")
    config_path = os.path.join(folder, "config.json")
    if not os.path.isfile(config_path):
        raise ValueError(f"`{argument}`: {folder!r} has no config.json (not a transformers model folder)")
    try:
        with open(config_path, encoding="utf-8") as f:
            found = json.load(f).get("model_type")
    except (OSError, ValueError) as e:
        raise ValueError(f"`{argument}`: {folder!r}: config.json is unreadable: {e}") from e
    if found != model_type:
        raise ValueError(f"`{argument}`: {folder!r} holds a {found!r} model, expected {model_type!r} ({what})")
    return folder


def _load(class_name: str, folder: str, argument: str) -> Any:
    """``transformers.<class_name>.from_pretrained(folder)`` with local files
    only; a failure is re-raised as ValueError naming argument and folder."""
    cls = getattr(_transformers(), class_name)
    try:
        return cls.from_pretrained(folder, local_files_only=True)
    except Exception as e:
        raise ValueError(f"`{argument}`: {folder!r}: {class_name}.from_pretrained failed: {e}") from e


def _check_prompts(prompts: Sequence[str]) -> List[str]:
    if isinstance(prompts, str):
        raise TypeError("`prompts` must be a list of strings, got one string (write [prompt])")
    out = []
    for i, p in enumerate(prompts):
        if not isinstance(p, str):
            raise TypeError(f"`prompts[{i}]` must be a string, got {type(p).__name__}")
        text = p.strip().lower()
        if not text or "." in text:
            raise ValueError(f"`prompts[{i}]` = {p!r}: a prompt is a non-empty phrase without '.' (the phrase separator)")
        out.append(text)
    if not out:
        raise ValueError("`prompts` is empty: give at least one text prompt")
    return out


# ---------------------------------------------------------------------------
# DINOv2 descriptors


def _projection(projection: Union[None, Pca, ArrayLike], channels: int) -> Optional[Tuple[NDArray[np.float32], NDArray[np.float32]]]:
    """(mean (C,), matrix (k, C)) of a projection ``(f - mean) @ matrix.T``."""
    if projection is None:
        return None
    if isinstance(projection, Pca):
        mean, matrix = projection.mean, projection.components
    else:
        matrix = np.asarray(projection, dtype=np.float32)
        if matrix.ndim != 2 or matrix.shape[0] == 0:
            raise ValueError(f"`projection` has shape {matrix.shape}, expected (k, {channels})")
        mean = np.zeros(matrix.shape[1], np.float32)
    if matrix.shape[1] != channels:
        raise ValueError(f"`projection` has shape {matrix.shape}, expected (k, {channels}) for a model of {channels} channels")
    if not np.isfinite(matrix).all() or not np.isfinite(mean).all():
        raise ValueError("`projection` has non-finite entries")
    return np.ascontiguousarray(mean, np.float32), np.ascontiguousarray(matrix, np.float32)


class Dinov2Features:
    """DINOv2 patch features of RGB images (a
    :class:`d3fields.features.FeatureExtractor`), from a transformers
    ``Dinov2Model``.

    Calling it on an (H, W, 3) uint8 RGB image returns (h, w, C) float32 with
    ``(h, w) = patch_grid(H, W, pixels_per_patch)``; :meth:`frame` does a list
    of images (the views of one frame) in one forward pass per image size
    (``batch=True``) or one pass per image. ``projection`` (a
    :class:`d3fields.Pca` or a (k, C) matrix P) returns ``(f − mean) Pᵀ`` (k
    channels; mean 0 for a matrix) instead of the C-channel tokens.
    """

    def __init__(
        self,
        model: Any,
        pixels_per_patch: int = PIXELS_PER_PATCH,
        batch: bool = True,
        projection: Union[None, Pca, ArrayLike] = None,
        device: str = "cpu",
    ) -> None:
        config: Any = getattr(model, "config", None)
        if getattr(config, "model_type", None) != "dinov2":
            raise TypeError(f"`model` must be a transformers Dinov2Model, got {type(model).__name__}")
        torch = _torch()
        patch = config.patch_size
        patch_size = int(patch if isinstance(patch, int) else patch[0])
        self._extractor = DINOv2Extractor(self._forward, pixels_per_patch=pixels_per_patch, patch_size=patch_size)
        self.model = model.to(device).eval()
        self.device = device
        self.batch = bool(batch)
        self.hidden_size = int(config.hidden_size)
        proj = _projection(projection, self.hidden_size)
        self._proj = None if proj is None else (torch.from_numpy(proj[0]).to(device), torch.from_numpy(proj[1]).to(device))

    @classmethod
    def from_pretrained(
        cls,
        path_or_model: Union[_PathLike, Any],
        pixels_per_patch: int = PIXELS_PER_PATCH,
        batch: bool = True,
        projection: Union[None, Pca, ArrayLike] = None,
        device: str = "cpu",
    ) -> "Dinov2Features":
        """A ``Dinov2Model`` from a local folder (``Dinov2Model.from_pretrained``,
        local files only) or an already built model. A missing folder raises
        ``FileNotFoundError``, another architecture or a config the class
        rejects ``ValueError``, both naming ``path_or_model`` and the folder."""
        if isinstance(path_or_model, (str, os.PathLike)):
            folder = _model_folder(path_or_model, "path_or_model", "dinov2", "Dinov2Model")
            path_or_model = _load("Dinov2Model", folder, "path_or_model")
        return cls(path_or_model, pixels_per_patch=pixels_per_patch, batch=batch, projection=projection, device=device)

    @property
    def pixels_per_patch(self) -> int:
        """Image pixels per grid cell."""
        return self._extractor.pixels_per_patch

    @property
    def patch_size(self) -> int:
        """The model's patch size, pixels (14 for DINOv2)."""
        return self._extractor.patch_size

    @property
    def channels(self) -> int:
        """Channels C of the returned grid (k with a projection)."""
        return self.hidden_size if self._proj is None else int(self._proj[1].shape[0])

    def grid(self, height: int, width: int) -> Tuple[int, int]:
        """The (h, w) grid of an H × W image."""
        return self._extractor.grid(height, width)

    def preprocess(self, image: Any) -> NDArray[np.float32]:
        """(H, W, 3) uint8 RGB -> (1, 3, h·14, w·14) float32: the same resize and
        RGB ImageNet normalisation as :class:`DINOv2Extractor`."""
        return self._extractor.preprocess(image)

    def _forward(self, x: NDArray[np.float32]) -> NDArray[np.float32]:
        """(B, 3, h·14, w·14) -> (B, h·w, C) patch tokens (projected if asked)."""
        torch = _torch()
        with torch.inference_mode():
            tokens = self.model(pixel_values=torch.from_numpy(x).to(self.device)).last_hidden_state[:, 1:]
            if self._proj is not None:
                mean, matrix = self._proj
                tokens = (tokens - mean) @ matrix.T
            out: NDArray[np.float32] = tokens.float().cpu().numpy()
        return out

    def __call__(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """(h, w, C) float32 features of one (H, W, 3) uint8 RGB image."""
        return self._extractor(image)

    def frame(self, images: Sequence[Any]) -> List[NDArray[np.float32]]:
        """The (h, w, C) features of each image, in order; images of the same
        size share one forward pass when ``batch`` is set."""
        inputs = [self.preprocess(check_image(im, f"images[{i}]")) for i, im in enumerate(images)]
        out: List[Optional[NDArray[np.float32]]] = [None] * len(inputs)
        groups: Dict[Tuple[int, int], List[int]] = {}
        for i, x in enumerate(inputs):
            groups.setdefault((x.shape[2], x.shape[3]), []).append(i)
        for (hh, ww), members in groups.items():
            rows, cols = hh // self.patch_size, ww // self.patch_size
            chunks = [members] if self.batch else [[i] for i in members]
            for chunk in chunks:
                tokens = self._forward(np.concatenate([inputs[i] for i in chunk]))
                for j, i in enumerate(chunk):
                    out[i] = tokens_to_grid(tokens[j], rows, cols)
        return [o for o in out if o is not None]


# ---------------------------------------------------------------------------
# Instance masks: boxes -> masks -> labels


@dataclass(frozen=True)
class Detections:
    """Boxes of one image: ``boxes`` (n, 4) float32 x0, y0, x1, y1 pixels,
    ``scores`` (n,) float32, ``prompt_ids`` (n,) int64 (index into the prompts)."""

    boxes: NDArray[np.float32]
    scores: NDArray[np.float32]
    prompt_ids: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.scores.shape[0])


@dataclass(frozen=True)
class Segmentation:
    """An image's instances: ``labels`` (H, W) int32 (0 = background, k = 1..K
    in descending score order) and, per label k at index k − 1, its
    ``prompts`` (str), ``prompt_ids``, ``boxes`` (K, 4) pixels and ``scores``."""

    labels: NDArray[np.int32]
    prompts: List[str]
    prompt_ids: NDArray[np.int64]
    boxes: NDArray[np.float32]
    scores: NDArray[np.float32]

    @property
    def num_labels(self) -> int:
        """K, the number of instances (background not counted)."""
        return len(self.prompts)

    @property
    def classes(self) -> NDArray[np.uint32]:
        """(K + 1,) class of each label for :func:`d3fields.associate`:
        0 for background, prompt index + 1 otherwise."""
        return np.concatenate([[0], self.prompt_ids + 1]).astype(np.uint32)


def labels_from_masks(
    masks: ArrayLike, scores: ArrayLike, min_area_px: int = MIN_AREA_PX
) -> Tuple[NDArray[np.int32], NDArray[np.int64]]:
    """(n, H, W) boolean masks with (n,) scores -> ((H, W) int32 labels, kept).

    A pixel goes to the highest-scoring mask that covers it (ties: the lower
    index). Masks left with fewer than ``min_area_px`` pixels are dropped and
    their pixels go to the next mask covering them, repeatedly. The kept
    masks, in descending score order, are labels 1..K; ``kept`` (K,) are their
    indices into ``masks``."""
    m = np.asarray(masks, dtype=bool)
    s = np.asarray(scores, dtype=np.float64)
    if m.ndim != 3:
        raise ValueError(f"`masks` has shape {m.shape}, expected (n, H, W)")
    if s.shape != (m.shape[0],):
        raise ValueError(f"`scores` has shape {s.shape}, expected ({m.shape[0]},)")
    if min_area_px < 0:
        raise ValueError(f"`min_area_px` must be ≥ 0, got {min_area_px}")
    order = np.argsort(-s, kind="stable")
    alive = np.ones(m.shape[0], dtype=bool)
    while True:
        owner = np.full(m.shape[1:], -1, dtype=np.int64)
        for i in order:
            if alive[i]:
                owner[(owner < 0) & m[i]] = i
        area = np.bincount(owner[owner >= 0], minlength=m.shape[0])
        small = alive & (area < max(min_area_px, 1))
        if not small.any():
            break
        alive &= ~small
    kept = np.array([i for i in order if alive[i]], dtype=np.int64)
    lut = np.zeros(m.shape[0] + 1, dtype=np.int32)
    lut[kept + 1] = np.arange(1, len(kept) + 1, dtype=np.int32)
    return lut[owner + 1], kept


#: A detector: (image, prompts, box_threshold, text_threshold) -> Detections.
Detector = Callable[[NDArray[np.uint8], List[str], float, float], Detections]
#: A box segmenter: (image, boxes (n, 4) pixels) -> (n, H, W) boolean masks.
BoxSegmenter = Callable[[NDArray[np.uint8], NDArray[np.float32]], NDArray[np.bool_]]


def _grounding_dino(model: Any, processor: Any, device: str) -> Detector:
    """Grounding DINO as a :data:`Detector`. A box's score for a prompt is
    the highest token probability over that prompt's tokens; the box takes
    the prompt with the highest score and is kept when that score exceeds
    both thresholds."""
    torch = _torch()
    max_text_len = int(model.config.max_text_len)

    def detect(image: NDArray[np.uint8], prompts: List[str], box_threshold: float, text_threshold: float) -> Detections:
        text = ". ".join(prompts) + "."
        spans: List[Tuple[int, int]] = []
        start = 0
        for prompt in prompts:
            spans.append((start, start + len(prompt)))
            start += len(prompt) + 2
        inputs = processor(images=image, text=text, return_tensors="pt")
        offsets = processor.tokenizer(text, return_offsets_mapping=True)["offset_mapping"]
        with torch.inference_mode():
            out = model(**{k: v.to(device) for k, v in inputs.items()})
        probs = torch.sigmoid(out.logits[0].float()).cpu().numpy()  # (Q, max_text_len)
        n_tokens = min(len(offsets), max_text_len, probs.shape[1])
        per_prompt = np.zeros((probs.shape[0], len(prompts)), np.float32)
        for t in range(n_tokens):
            s, e = offsets[t]
            if e <= s:
                continue  # special tokens
            for j, (ps, pe) in enumerate(spans):
                if ps <= s and e <= pe:
                    per_prompt[:, j] = np.maximum(per_prompt[:, j], probs[:, t])
        score = per_prompt.max(axis=1)
        prompt_ids = per_prompt.argmax(axis=1).astype(np.int64)
        keep = (score > box_threshold) & (score > text_threshold)
        h, w = image.shape[:2]
        cx, cy, bw, bh = out.pred_boxes[0].float().cpu().numpy().T
        boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1) * np.array([w, h, w, h], np.float32)
        return Detections(boxes[keep].astype(np.float32), score[keep].astype(np.float32), prompt_ids[keep])

    return detect


def _sam(model: Any, processor: Any, device: str) -> BoxSegmenter:
    """SAM as a :data:`BoxSegmenter`: one mask per box (``multimask_output=False``),
    upscaled to the image and thresholded at 0 by the processor."""
    torch = _torch()

    def masks(image: NDArray[np.uint8], boxes: NDArray[np.float32]) -> NDArray[np.bool_]:
        h, w = image.shape[:2]
        if len(boxes) == 0:
            return np.zeros((0, h, w), dtype=bool)
        inputs = processor(images=image, input_boxes=[np.asarray(boxes, np.float32).tolist()], return_tensors="pt")
        with torch.inference_mode():
            out = model(
                pixel_values=inputs["pixel_values"].to(device),
                input_boxes=inputs["input_boxes"].float().to(device),
                multimask_output=False,
            )
        upscaled = processor.post_process_masks(out.pred_masks.cpu(), inputs["original_sizes"], inputs["reshaped_input_sizes"])
        result: NDArray[np.bool_] = upscaled[0][:, 0].numpy().astype(bool)
        return result

    return masks


class GroundedSam:
    """Text prompts -> instance labels: a detector (boxes, scores, prompts)
    followed by a box segmenter (one mask per box), as Grounded-SAM does.

    ``GroundedSam(detector, box_segmenter)`` takes any two callables (see
    :data:`Detector`, :data:`BoxSegmenter`); :meth:`from_pretrained` builds
    them from local Grounding DINO and SAM folders.
    """

    def __init__(
        self,
        detector: Detector,
        box_segmenter: BoxSegmenter,
        min_area_px: int = MIN_AREA_PX,
        max_instances: int = MAX_INSTANCES,
    ) -> None:
        if min_area_px < 0:
            raise ValueError(f"`min_area_px` must be ≥ 0, got {min_area_px}")
        if max_instances < 1:
            raise ValueError(f"`max_instances` must be ≥ 1, got {max_instances}")
        self.detector = detector
        self.box_segmenter = box_segmenter
        self.min_area_px = int(min_area_px)
        self.max_instances = int(max_instances)

    @classmethod
    def from_pretrained(
        cls,
        detector_path: _PathLike,
        sam_path: _PathLike,
        device: str = "cpu",
        min_area_px: int = MIN_AREA_PX,
        max_instances: int = MAX_INSTANCES,
    ) -> "GroundedSam":
        """``GroundingDinoForObjectDetection`` + ``GroundingDinoProcessor`` from
        ``detector_path`` and ``SamModel`` + ``SamProcessor`` from ``sam_path``
        (local files only). A missing folder raises ``FileNotFoundError``,
        another architecture, a config the class rejects or a missing processor
        ``ValueError``, naming the argument and the folder."""
        det = _model_folder(detector_path, "detector_path", "grounding-dino", "GroundingDinoForObjectDetection")
        sam = _model_folder(sam_path, "sam_path", "sam", "SamModel")
        det_model = _load("GroundingDinoForObjectDetection", det, "detector_path").to(device).eval()
        det_processor = _load("GroundingDinoProcessor", det, "detector_path")
        sam_model = _load("SamModel", sam, "sam_path").to(device).eval()
        sam_processor = _load("SamProcessor", sam, "sam_path")
        return cls(
            _grounding_dino(det_model, det_processor, device),
            _sam(sam_model, sam_processor, device),
            min_area_px=min_area_px,
            max_instances=max_instances,
        )

    def detect(
        self, image: Any, prompts: Sequence[str], box_threshold: float = BOX_THRESHOLD, text_threshold: float = TEXT_THRESHOLD
    ) -> Detections:
        """The detector's boxes for ``prompts`` on an (H, W, 3) uint8 RGB image."""
        rgb = check_image(image)
        return self.detector(rgb, _check_prompts(prompts), float(box_threshold), float(text_threshold))

    def segment_boxes(self, image: Any, detections: Detections, prompts: Sequence[str]) -> Segmentation:
        """Masks of given boxes -> labels: boxes are clipped to the image (a box
        with nothing inside it is dropped), the ``max_instances`` best are
        segmented, overlaps resolved by score, small masks dropped."""
        rgb = check_image(image)
        names = _check_prompts(prompts)
        h, w = rgb.shape[:2]
        boxes = np.asarray(detections.boxes, np.float32).reshape(-1, 4)
        scores = np.asarray(detections.scores, np.float32).reshape(-1)
        ids = np.asarray(detections.prompt_ids, np.int64).reshape(-1)
        if not (len(boxes) == len(scores) == len(ids)):
            raise ValueError(f"`detections`: {len(boxes)} boxes, {len(scores)} scores, {len(ids)} prompt ids")
        if len(ids) and (ids.min() < 0 or ids.max() >= len(names)):
            raise ValueError(f"`detections.prompt_ids` must be in [0, {len(names)})")
        clipped = np.clip(boxes, 0.0, np.array([w, h, w, h], np.float32))
        inside = np.isfinite(boxes).all(axis=1) & (clipped[:, 2] > clipped[:, 0]) & (clipped[:, 3] > clipped[:, 1])
        keep = np.flatnonzero(inside)
        keep = keep[np.argsort(-scores[keep], kind="stable")][: self.max_instances]
        masks = np.asarray(self.box_segmenter(rgb, clipped[keep]), dtype=bool) if len(keep) else np.zeros((0, h, w), bool)
        if masks.shape != (len(keep), h, w):
            raise ValueError(f"the box segmenter returned shape {masks.shape}, expected ({len(keep)}, {h}, {w})")
        labels, kept = labels_from_masks(masks, scores[keep], self.min_area_px)
        chosen = keep[kept]
        return Segmentation(
            labels=labels,
            prompts=[names[i] for i in ids[chosen]],
            prompt_ids=ids[chosen],
            boxes=clipped[chosen],
            scores=scores[chosen],
        )

    def segment(
        self, image: Any, prompts: Sequence[str], box_threshold: float = BOX_THRESHOLD, text_threshold: float = TEXT_THRESHOLD
    ) -> Segmentation:
        """(H, W, 3) uint8 RGB and text prompts -> :class:`Segmentation`; no
        box above the thresholds gives all-background labels."""
        return self.segment_boxes(image, self.detect(image, prompts, box_threshold, text_threshold), prompts)


# ---------------------------------------------------------------------------
# Both, for the loaders


def _rgb_bytes(view: View, i: int) -> NDArray[np.uint8]:
    color = view.color
    if color is None:
        raise ValueError(f"`views[{i}]` has no colour: the models need the RGB image")
    return np.asarray(np.round(np.clip(color, 0.0, 1.0) * 255.0), dtype=np.uint8)


class Perception:
    """Descriptors and instance masks for every view of a frame.

    ``features`` is any feature extractor (e.g. :class:`Dinov2Features`;
    None: the loader's colour stand-in), ``segmenter`` a :class:`GroundedSam`
    (None: no instances), ``prompts`` its text prompts (one class each).
    Pass ``features``, ``labels`` and ``num_instances`` to a loader::

        views = d3fields.load_reference_frame(root, t, features=p.features,
                                              labels=p.labels, num_instances=p.num_instances)
        views = p.associate(views)   # per-view ids -> scene instances

    or call :meth:`views` on views you already have.
    """

    def __init__(
        self,
        features: Optional[Callable[[NDArray[np.uint8]], Any]] = None,
        segmenter: Optional[GroundedSam] = None,
        prompts: Sequence[str] = (),
        box_threshold: float = BOX_THRESHOLD,
        text_threshold: float = TEXT_THRESHOLD,
        voxel_m: Optional[float] = None,
        iou: Optional[float] = None,
    ) -> None:
        self.features = features
        self.segmenter = segmenter
        self.prompts = _check_prompts(prompts) if segmenter is not None else [p for p in prompts]
        self.box_threshold = float(box_threshold)
        self.text_threshold = float(text_threshold)
        self.voxel_m = voxel_m
        self.iou = iou
        #: The last segmentation of each camera index (filled by ``labels``).
        self.segmentations: Dict[int, Segmentation] = {}

    @property
    def num_instances(self) -> Optional[int]:
        """Instance channels of the ``labels`` callback's views
        (``max_instances + 1``), None without a segmenter."""
        return None if self.segmenter is None else self.segmenter.max_instances + 1

    @property
    def labels(self) -> Optional[Callable[[int, NDArray[np.uint8]], NDArray[np.uint16]]]:
        """The loaders' ``labels(camera, rgb) -> (H, W)`` callback (per-view
        ids), None without a segmenter."""
        if self.segmenter is None:
            return None

        def labels(camera: int, rgb: NDArray[np.uint8]) -> NDArray[np.uint16]:
            seg = self.segment(rgb)
            self.segmentations[int(camera)] = seg
            return seg.labels.astype(np.uint16)

        return labels

    def segment(self, image: Any) -> Segmentation:
        """The segmenter on one image with this perception's prompts."""
        if self.segmenter is None:
            raise ValueError("this Perception has no segmenter")
        return self.segmenter.segment(image, self.prompts, self.box_threshold, self.text_threshold)

    def associate(self, views: Sequence[View], segmentations: Optional[Sequence[Segmentation]] = None) -> List[View]:
        """Views whose per-view ids are replaced by scene instances
        (:func:`d3fields.associate`, classes = prompts); every view gets
        ``num_instances`` = K + 1 for the K scene instances. Without
        ``segmentations``, those the ``labels`` callback kept per camera."""
        views = list(views)
        if segmentations is None:
            missing = [i for i in range(len(views)) if i not in self.segmentations]
            if missing:
                raise ValueError(f"no segmentation for views {missing}: load them with `labels=perception.labels` first")
            segmentations = [self.segmentations[i] for i in range(len(views))]
        if len(segmentations) != len(views):
            raise ValueError(f"`segmentations` has {len(segmentations)} items for {len(views)} views")
        consensus = associate(
            [(v.camera, v.depth, s.labels.astype(np.uint16), s.classes) for v, s in zip(views, segmentations)],
            voxel_m=self.voxel_m,
            iou=self.iou,
        )
        k = max([int(c.max()) for c in consensus] + [0]) + 1
        return [
            View(v.camera, v.depth, v.features, c, color=v.color, num_instances=k)
            for v, c in zip(views, consensus)
        ]

    def goal(
        self,
        image: Any,
        camera: Camera,
        labels: Optional[ArrayLike] = None,
        classes: Optional[Sequence[int]] = None,
        first_object: int = 0,
    ) -> Tuple[Tuple[GoalImage, List[Tuple[int, int]], Camera], List[int]]:
        """A goal image for :class:`d3fields.Controller` from an (H, W, 3)
        uint8 RGB image and the camera that saw it (W × H pixels).

        Descriptors come from ``features`` (the colour stand-in,
        :func:`d3fields.color_features`, without it: then the views must be
        loaded without ``features`` too). Instances come from the segmenter
        with this perception's prompts (label k's class is its prompt index +
        1, as the views' per-view ids), or, without one, from ``labels`` (an
        (H, W) integer image, 0 = background) with ``classes``, the class of
        each label 1..K. Label k becomes goal object ``first_object + k − 1``
        (give the next goal image ``first_object`` = the objects so far).
        Returns ``((goal, objects, camera), classes)``: the tuple is one item
        of the controller's ``goal_images``, ``classes`` the class of each of
        its objects::

            goal, classes = perception.goal(rgb, camera)
            controller = d3fields.Controller([goal], classes, ids="per_view")
        """
        rgb = check_image(image)
        if not isinstance(camera, Camera):
            raise TypeError(f"`camera` must be a d3fields.Camera, got {type(camera).__name__}")
        height, width = rgb.shape[:2]
        if (camera.width, camera.height) != (width, height):
            raise ValueError(
                f"`image` is {width} × {height} pixels but `camera` is {camera.width} × {camera.height}"
            )
        if first_object < 0:
            raise ValueError(f"`first_object` must be ≥ 0, got {first_object}")
        if self.segmenter is not None:
            if labels is not None or classes is not None:
                raise ValueError("`labels` and `classes` are for a Perception without a segmenter")
            seg = self.segment(rgb)
            label_image = np.asarray(seg.labels)
            goal_classes = [int(c) for c in seg.classes[1:]]
        else:
            if labels is None or classes is None:
                raise ValueError("without a segmenter, give the goal's `labels` (H, W) and the `classes` of labels 1..K")
            label_image = np.asarray(labels)
            if label_image.shape != (height, width) or not np.issubdtype(label_image.dtype, np.integer):
                raise ValueError(f"`labels` must be ({height}, {width}) integers, got {label_image.shape} {label_image.dtype}")
            if label_image.size and label_image.min() < 0:
                raise ValueError("`labels` must be ≥ 0 (0 = background)")
            goal_classes = [int(c) for c in classes]
            largest = int(label_image.max()) if label_image.size else 0
            if len(goal_classes) != largest:
                raise ValueError(f"`classes` has {len(goal_classes)} items for labels 1..{largest}")
        if self.features is None:
            feats = color_features(rgb)
        else:
            feats = np.asarray(self.features(rgb), np.float32)
        goal = GoalImage(feats, width, height, label_image)
        objects = [(k, first_object + k - 1) for k in range(1, len(goal_classes) + 1)]
        return (goal, objects, camera), goal_classes

    def views(self, views: Sequence[View]) -> List[View]:
        """Views (with colour) of one frame -> views with this perception's
        descriptors (one batched pass with :class:`Dinov2Features`) and scene
        instances (segmented per view, then associated)."""
        views = list(views)
        images = [_rgb_bytes(v, i) for i, v in enumerate(views)]
        if self.features is None:
            feats = [v.features for v in views]
        elif isinstance(self.features, Dinov2Features):
            feats = self.features.frame(images)
        else:
            feats = [np.asarray(self.features(im)) for im in images]
        if self.segmenter is None:
            return [
                View(v.camera, v.depth, f, v.masks, color=v.color, num_instances=v.num_instances)
                for v, f in zip(views, feats)
            ]
        segs = [self.segment(im) for im in images]
        for i, s in enumerate(segs):
            self.segmentations[i] = s
        with_features = [
            View(v.camera, v.depth, f, s.labels.astype(np.uint16), color=v.color, num_instances=self.num_instances)
            for v, f, s in zip(views, feats, segs)
        ]
        return self.associate(with_features, segs)
