"""d3fields.models: DINOv2, Grounding DINO and SAM through transformers, on
tiny random-weight models written to a temporary folder with
``save_pretrained`` and loaded back through the same ``from_pretrained`` a
user calls (nothing is downloaded).

What can be known without trained weights is asserted: shapes and dtypes,
that a feature cell covers the pixels it claims (RGB order and ImageNet
normalisation against a numpy reimplementation), the same tokens as the
original DINOv2 code path (``DINOv2Extractor.from_hub`` on an independent
implementation of the original architecture), the box → mask → label
plumbing with fixed boxes, the detector's token → prompt bookkeeping on
logits we choose, and a field from these callbacks through mesh, keypoints
and one tracking step.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Dict, List

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs torch and transformers (pip install -r crates/d3fields-py/requirements-test.txt)")
pytest.importorskip("transformers", reason="needs torch and transformers (pip install -r crates/d3fields-py/requirements-test.txt)")

import d3fields  # noqa: E402
from d3fields import models as M  # noqa: E402
from d3fields.features import DINOv2Extractor  # noqa: E402

MEAN = np.array([0.485, 0.456, 0.406])
STD = np.array([0.229, 0.224, 0.225])


@pytest.fixture(scope="session")
def folders(tiny_model_folders: Dict[str, Path]) -> Dict[str, Path]:
    return tiny_model_folders


@pytest.fixture(scope="session")
def dinov2(folders: Dict[str, Path]) -> M.Dinov2Features:
    return M.Dinov2Features.from_pretrained(folders["dinov2"])


@pytest.fixture(scope="session")
def grounded_sam(folders: Dict[str, Path]) -> M.GroundedSam:
    return M.GroundedSam.from_pretrained(folders["detector"], folders["sam"])


def image(h: int, w: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3)).astype(np.uint8)


# --- Dinov2Features ---------------------------------------------------------


def test_dinov2_shapes_dtypes_and_batching(dinov2: M.Dinov2Features, folders: Dict[str, Path]) -> None:
    sizes = [(60, 80), (45, 120), (60, 80), (33, 21)]
    images = [image(h, w, i) for i, (h, w) in enumerate(sizes)]
    for n in range(1, 5):
        out = dinov2.frame(images[:n])
        assert len(out) == n
        for f, (h, w) in zip(out, sizes):
            assert f.shape == (h // 10, w // 10, 32) and f.dtype == np.float32 and f.flags.c_contiguous
    assert dinov2.channels == 32 and dinov2.patch_size == 14 and dinov2.grid(480, 640) == (48, 64)
    # One batched pass per size (views 0 and 2 together) gives each view's own tokens.
    batched = dinov2.frame(images)
    single = M.Dinov2Features.from_pretrained(folders["dinov2"], batch=False).frame(images)
    for a, b, im in zip(batched, single, images):
        np.testing.assert_allclose(a, b, atol=2e-5)
        np.testing.assert_allclose(a, dinov2(im), atol=2e-5)
    assert not np.allclose(batched[0], batched[2])  # different images, different features


def neutralised(folder: Path) -> Any:
    """The tiny model with no position embeddings and zero layer scales: each
    token is LayerNorm(patch embedding of its own 14 × 14 patch)."""
    from transformers import Dinov2Model

    model = Dinov2Model.from_pretrained(folder).eval()
    with torch.no_grad():
        model.embeddings.position_embeddings.zero_()
        for layer in model.encoder.layer:
            layer.layer_scale1.lambda1.zero_()
            layer.layer_scale2.lambda1.zero_()
    return model


def numpy_tokens(model: Any, pixels: np.ndarray) -> np.ndarray:
    """The neutralised model in numpy on a (14h, 14w, 3) float RGB image in
    [0, 255]: ImageNet normalisation (RGB), patch embedding, LayerNorm."""
    x = (pixels / 255.0 - MEAN) / STD
    h, w = x.shape[0] // 14, x.shape[1] // 14
    patches = x.reshape(h, 14, w, 14, 3).transpose(0, 2, 4, 1, 3).reshape(h, w, -1)  # (h, w, 3·14·14)
    conv = model.embeddings.patch_embeddings.projection
    weight = conv.weight.detach().numpy().astype(np.float64).reshape(conv.weight.shape[0], -1)
    tokens = patches @ weight.T + conv.bias.detach().numpy()
    mu, var = tokens.mean(-1, keepdims=True), tokens.var(-1, keepdims=True)
    ln = model.layernorm
    return (tokens - mu) / np.sqrt(var + ln.eps) * ln.weight.detach().numpy() + ln.bias.detach().numpy()


def test_dinov2_rgb_order_and_normalisation_against_numpy(folders: Dict[str, Path]) -> None:
    model = neutralised(folders["dinov2"])
    ext = M.Dinov2Features.from_pretrained(model, pixels_per_patch=14)
    img = image(56, 84, 3)
    img[:14, :14] = [255, 0, 0]  # a red patch: BGR would read it as blue
    feats = ext(img)
    assert feats.shape == (4, 6, 32)
    np.testing.assert_allclose(feats, numpy_tokens(model, img.astype(np.float64)), atol=1e-4)
    bgr = numpy_tokens(model, img[..., ::-1].astype(np.float64))
    assert np.abs(feats[0, 0] - bgr[0, 0]).max() > 0.1


def test_dinov2_a_cell_covers_its_pixels(folders: Dict[str, Path]) -> None:
    """Shift the image right by one cell (10 px at the default 10 px per
    patch; 14 px at 14): the grid shifts by one cell."""
    model = neutralised(folders["dinov2"])
    img = image(60, 80, 4)
    for ppp in (10, 14):
        ext = M.Dinov2Features.from_pretrained(model, pixels_per_patch=ppp)
        big = image(6 * ppp, 8 * ppp, 5)
        shifted = np.zeros_like(big)
        shifted[:, ppp:] = big[:, :-ppp]
        a, b = ext(big), ext(shifted)
        assert a.shape == b.shape == (6, 8, 32)
        # Away from the borders the resize reads the same pixels (the
        # half-pixel-centre resize clamps at the image edge).
        np.testing.assert_allclose(b[:, 2:-1], a[:, 1:-2], atol=1e-4)
        assert np.abs(b[:, 2:-1] - a[:, 2:-1]).max() > 0.1
    # The resize at 10 px per patch against numpy: (i + 0.5)·H/h − 0.5.
    ext = M.Dinov2Features.from_pretrained(model)
    ys = np.clip((np.arange(84) + 0.5) * 60 / 84 - 0.5, 0, 59)
    xs = np.clip((np.arange(112) + 0.5) * 80 / 112 - 0.5, 0, 79)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, 59), np.minimum(x0 + 1, 79)
    fy, fx = (ys - y0)[:, None, None], (xs - x0)[None, :, None]
    f = img.astype(np.float64)
    resized = (f[y0][:, x0] * (1 - fx) + f[y0][:, x1] * fx) * (1 - fy) + (f[y1][:, x0] * (1 - fx) + f[y1][:, x1] * fx) * fy
    np.testing.assert_allclose(ext(img), numpy_tokens(model, resized), atol=1e-4)


def test_dinov2_projection(dinov2: M.Dinov2Features, folders: Dict[str, Path]) -> None:
    images = [image(60, 80, 6), image(60, 80, 7)]
    wide = dinov2.frame(images)
    pca = d3fields.Pca.fit(np.concatenate([w.reshape(-1, 32) for w in wide]))
    narrow = M.Dinov2Features.from_pretrained(folders["dinov2"], projection=pca).frame(images)
    for w, n in zip(wide, narrow):
        assert n.shape == (6, 8, 3) and n.dtype == np.float32
        np.testing.assert_allclose(n.reshape(-1, 3), pca.project(w.reshape(-1, 32)), atol=1e-4)
    matrix = np.random.default_rng(0).normal(size=(5, 32)).astype(np.float32)
    by_matrix = M.Dinov2Features.from_pretrained(folders["dinov2"], projection=matrix)
    assert by_matrix.channels == 5
    np.testing.assert_allclose(by_matrix(images[0]), wide[0] @ matrix.T, atol=1e-4)
    with pytest.raises(ValueError, match=r"`projection` has shape \(5, 31\), expected \(k, 32\)"):
        M.Dinov2Features.from_pretrained(folders["dinov2"], projection=matrix[:, :31])


HUBCONF = '''
"""A minimal original-DINOv2 ViT (facebookresearch/dinov2's layout and
parameter names): PatchEmbed, cls/pos/mask tokens, blocks of
norm1-attn(qkv)-ls1 and norm2-mlp(fc1, GELU, fc2)-ls2, final norm."""
import torch
from torch import nn

DIM, DEPTH, HEADS, MLP, PATCH, IMG = {dim}, {depth}, {heads}, {mlp}, 14, {img}


class PatchEmbed(nn.Module):
    def __init__(self):
        super().__init__()
        self.proj = nn.Conv2d(3, DIM, PATCH, PATCH)

    def forward(self, x):
        return self.proj(x).flatten(2).transpose(1, 2)


class LayerScale(nn.Module):
    def __init__(self):
        super().__init__()
        self.gamma = nn.Parameter(torch.ones(DIM))

    def forward(self, x):
        return x * self.gamma


class Attention(nn.Module):
    def __init__(self):
        super().__init__()
        self.qkv = nn.Linear(DIM, 3 * DIM)
        self.proj = nn.Linear(DIM, DIM)

    def forward(self, x):
        b, n, c = x.shape
        qkv = self.qkv(x).reshape(b, n, 3, HEADS, c // HEADS).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0] * (c // HEADS) ** -0.5, qkv[1], qkv[2]
        attn = (q @ k.transpose(-2, -1)).softmax(dim=-1)
        return self.proj((attn @ v).transpose(1, 2).reshape(b, n, c))


class Mlp(nn.Module):
    def __init__(self):
        super().__init__()
        self.fc1 = nn.Linear(DIM, MLP)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(MLP, DIM)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    def __init__(self):
        super().__init__()
        self.norm1 = nn.LayerNorm(DIM, eps=1e-6)
        self.attn = Attention()
        self.ls1 = LayerScale()
        self.norm2 = nn.LayerNorm(DIM, eps=1e-6)
        self.mlp = Mlp()
        self.ls2 = LayerScale()

    def forward(self, x):
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class DinoVisionTransformer(nn.Module):
    def __init__(self):
        super().__init__()
        self.patch_embed = PatchEmbed()
        self.cls_token = nn.Parameter(torch.zeros(1, 1, DIM))
        self.pos_embed = nn.Parameter(torch.zeros(1, (IMG // PATCH) ** 2 + 1, DIM))
        self.mask_token = nn.Parameter(torch.zeros(1, DIM))
        self.blocks = nn.ModuleList([Block() for _ in range(DEPTH)])
        self.norm = nn.LayerNorm(DIM, eps=1e-6)

    def forward_features(self, x):
        x = self.patch_embed(x)
        assert x.shape[1] == self.pos_embed.shape[1] - 1, "this test model does not interpolate"
        x = torch.cat((self.cls_token.expand(x.shape[0], -1, -1), x), dim=1) + self.pos_embed
        for blk in self.blocks:
            x = blk(x)
        x = self.norm(x)
        return {{"x_norm_clstoken": x[:, 0], "x_norm_patchtokens": x[:, 1:]}}


def dinov2_vits14(pretrained=True):
    assert not pretrained, "nothing is downloaded"
    return DinoVisionTransformer()
'''


def hf_to_original(state: Dict[str, Any], depth: int) -> Dict[str, Any]:
    """A transformers Dinov2Model state dict in the original DINOv2 names
    (q, k, v stacked into qkv)."""
    out = {
        "cls_token": state["embeddings.cls_token"],
        "pos_embed": state["embeddings.position_embeddings"],
        "mask_token": state["embeddings.mask_token"],
        "patch_embed.proj.weight": state["embeddings.patch_embeddings.projection.weight"],
        "patch_embed.proj.bias": state["embeddings.patch_embeddings.projection.bias"],
        "norm.weight": state["layernorm.weight"],
        "norm.bias": state["layernorm.bias"],
    }
    for i in range(depth):
        p = f"encoder.layer.{i}."
        a = p + "attention."
        for kind in ("weight", "bias"):
            out[f"blocks.{i}.attn.qkv.{kind}"] = torch.cat([state[a + f"{n}_proj.{kind}"] for n in "qkv"])
            out[f"blocks.{i}.attn.proj.{kind}"] = state[a + f"o_proj.{kind}"]
            for n in ("norm1", "norm2"):
                out[f"blocks.{i}.{n}.{kind}"] = state[p + f"{n}.{kind}"]
            for n in ("fc1", "fc2"):
                out[f"blocks.{i}.mlp.{n}.{kind}"] = state[p + f"mlp.{n}.{kind}"]
        out[f"blocks.{i}.ls1.gamma"] = state[p + "layer_scale1.lambda1"]
        out[f"blocks.{i}.ls2.gamma"] = state[p + "layer_scale2.lambda1"]
    return out


def test_dinov2_features_match_the_hub_extractor(dinov2: M.Dinov2Features, tmp_path: Path) -> None:
    """The same weights through DINOv2Extractor.from_hub (an independent
    implementation of the original architecture, loaded with torch.hub from
    a local folder) give the same patch grid. The image's 4 × 4 grid is the
    config's, so neither side interpolates position embeddings."""
    cfg = dinov2.model.config
    repo = tmp_path / "dinov2_repo"
    repo.mkdir()
    mlp = int(cfg.hidden_size * cfg.mlp_ratio)
    (repo / "hubconf.py").write_text(
        HUBCONF.format(dim=cfg.hidden_size, depth=cfg.num_hidden_layers, heads=cfg.num_attention_heads, mlp=mlp, img=cfg.image_size)
    )
    weights = tmp_path / "dinov2_vits14_pretrain.pth"
    torch.save(hf_to_original(dinov2.model.state_dict(), cfg.num_hidden_layers), weights)
    hub = DINOv2Extractor.from_hub(repo, weights)
    img = image(40, 40, 8)
    ours = dinov2(img)
    assert ours.shape == (4, 4, 32)
    np.testing.assert_allclose(hub(img), ours, atol=1e-4)


# --- boxes -> masks -> labels -------------------------------------------------


def test_labels_from_masks_overlaps_by_score_and_area() -> None:
    masks = np.zeros((4, 10, 10), bool)
    masks[0, 0:6, 0:6] = True  # score 0.5
    masks[1, 3:10, 3:10] = True  # score 0.9: wins the overlap
    masks[2, 0:2, 8:10] = True  # 4 px: too small
    masks[3, 4:6, 4:6] = True  # inside mask 1 with a lower score: nothing left
    labels, kept = M.labels_from_masks(masks, [0.5, 0.9, 0.8, 0.1], min_area_px=5)
    assert labels.dtype == np.int32 and labels.shape == (10, 10)
    assert kept.tolist() == [1, 0]
    expected = np.zeros((10, 10), np.int32)
    expected[0:6, 0:6] = 2
    expected[3:10, 3:10] = 1
    np.testing.assert_array_equal(labels, expected)
    # A dropped mask gives its pixels to the next mask under it.
    masks = np.zeros((2, 4, 4), bool)
    masks[0] = True
    masks[1, 0, 0] = True
    labels, kept = M.labels_from_masks(masks, [0.2, 0.9], min_area_px=2)
    assert kept.tolist() == [0] and (labels == 1).all()
    with pytest.raises(ValueError, match=r"`scores` has shape \(1,\), expected \(2,\)"):
        M.labels_from_masks(masks, [0.5])


def box_fill(image: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """A stand-in box segmenter: the mask is the box's pixels."""
    h, w = image.shape[:2]
    v, u = np.mgrid[0:h, 0:w]
    return np.stack([(u + 0.5 >= x0) & (u + 0.5 < x1) & (v + 0.5 >= y0) & (v + 0.5 < y1) for x0, y0, x1, y1 in boxes]).reshape(-1, h, w)


def fixed(boxes: List[List[float]], scores: List[float], ids: List[int]) -> M.Detections:
    return M.Detections(np.array(boxes, np.float32).reshape(-1, 4), np.array(scores, np.float32), np.array(ids, np.int64))


def test_box_mask_label_plumbing_with_fixed_boxes(grounded_sam: M.GroundedSam) -> None:
    img = image(40, 60, 9)
    dets = fixed(
        [[0, 0, 20, 20], [10, 10, 40, 30], [100, 100, 120, 120], [-30, 5, -1, 15], [45, 25, 58, 38]],
        [0.6, 0.9, 0.99, 0.95, 0.4],
        [0, 1, 1, 0, 1],
    )
    seg = M.GroundedSam(lambda *a: dets, box_fill, min_area_px=10).segment_boxes(img, dets, ["mug", "shoe"])
    # The two boxes outside the image are dropped; the three others are one label each, by score.
    assert seg.num_labels == 3 and seg.prompts == ["shoe", "mug", "shoe"]
    np.testing.assert_allclose(seg.scores, [0.9, 0.6, 0.4])
    np.testing.assert_allclose(seg.boxes, [[10, 10, 40, 30], [0, 0, 20, 20], [45, 25, 58, 38]])
    assert seg.classes.tolist() == [0, 2, 1, 2]
    expected = np.zeros((40, 60), np.int32)
    expected[0:20, 0:20] = 2
    expected[10:30, 10:40] = 1  # the higher score wins the overlap
    expected[25:38, 45:58] = 3
    np.testing.assert_array_equal(seg.labels, expected)
    # A box partly outside is clipped to the image.
    part = fixed([[50, 30, 90, 70]], [0.5], [0])
    seg = M.GroundedSam(lambda *a: part, box_fill).segment_boxes(img, part, ["mug"])
    np.testing.assert_allclose(seg.boxes, [[50, 30, 60, 40]])
    assert (seg.labels[30:, 50:] == 1).all() and seg.labels.sum() == 100
    # max_instances keeps the best boxes.
    seg = M.GroundedSam(lambda *a: dets, box_fill, min_area_px=10, max_instances=1).segment_boxes(img, dets, ["mug", "shoe"])
    assert seg.num_labels == 1 and seg.scores.tolist() == pytest.approx([0.9])
    # No boxes: a view with no instances.
    none = fixed([], [], [])
    seg = M.GroundedSam(lambda *a: none, box_fill).segment(img, ["mug"])
    assert seg.num_labels == 0 and seg.labels.shape == (40, 60) and not seg.labels.any()
    # The real (tiny) SAM on the same boxes: one boolean mask per box at the image size.
    sam = grounded_sam
    masks = sam.box_segmenter(img, seg.boxes)
    assert masks.shape == (0, 40, 60)
    masks = sam.box_segmenter(img, np.array([[0, 0, 20, 20], [10, 10, 40, 30]], np.float32))
    assert masks.shape == (2, 40, 60) and masks.dtype == np.bool_
    seg = M.GroundedSam(lambda *a: dets, sam.box_segmenter, min_area_px=0).segment(img, ["mug", "shoe"])
    assert seg.labels.shape == (40, 60) and seg.labels.dtype == np.int32
    assert set(np.unique(seg.labels).tolist()) <= set(range(seg.num_labels + 1))


def test_detector_tokens_to_prompts(folders: Dict[str, Path]) -> None:
    """Grounding DINO's logits and boxes -> Detections, on a stand-in model
    whose outputs we choose: the prompt of a box is the phrase whose tokens
    score highest; special tokens and "." count for no prompt; boxes are
    (cx, cy, w, h) in [0, 1] of the image."""
    from transformers import GroundingDinoProcessor

    processor = GroundingDinoProcessor.from_pretrained(folders["detector"])
    ids = processor.tokenizer("red mug. shoe.")["input_ids"]
    assert ids[0] == 101 and ids[-1] == 102 and ids.count(1012) == 2  # [CLS] red mug . shoe . [SEP]
    logits = torch.full((1, 4, 32), -10.0)
    logits[0, 0, 2] = 3.0  # "mug" -> prompt 0, score sigmoid(3)
    logits[0, 1, 4] = 2.0  # "shoe" -> prompt 1
    logits[0, 2, 0] = 9.0  # [CLS] only: no prompt, dropped
    logits[0, 2, 3] = 9.0  # "." only
    logits[0, 3, 1] = -2.0  # "red": below the threshold
    boxes = torch.tensor([[[0.5, 0.5, 0.2, 0.4], [0.25, 0.75, 0.5, 0.5], [0.5, 0.5, 1, 1], [0.5, 0.5, 1, 1]]])
    calls: List[Dict[str, Any]] = []

    class Model:
        config = SimpleNamespace(max_text_len=32)

        def __call__(self, **inputs: Any) -> Any:
            calls.append(inputs)
            return SimpleNamespace(logits=logits, pred_boxes=boxes)

    detect = M._grounding_dino(Model(), processor, "cpu")
    det = M.GroundedSam(detect, box_fill).detect(image(40, 60, 0), ["Red mug ", "shoe"], box_threshold=0.3, text_threshold=0.25)
    assert calls[0]["input_ids"][0].tolist() == ids
    assert det.prompt_ids.tolist() == [0, 1]
    np.testing.assert_allclose(det.scores, 1 / (1 + np.exp([-3.0, -2.0])), rtol=1e-6)
    np.testing.assert_allclose(det.boxes, [[24, 12, 36, 28], [0, 20, 30, 40]], atol=1e-5)


def test_grounded_sam_from_pretrained_end_to_end(grounded_sam: M.GroundedSam) -> None:
    img = image(48, 64, 10)
    seg = grounded_sam.segment(img, ["mug", "shoe"], box_threshold=0.0, text_threshold=0.0)
    assert seg.labels.shape == (48, 64) and seg.labels.dtype == np.int32
    assert 1 <= seg.num_labels <= M.MAX_INSTANCES
    assert set(seg.prompts) <= {"mug", "shoe"} and len(seg.prompt_ids) == len(seg.scores) == seg.num_labels
    assert (np.diff(seg.scores) <= 0).all()
    assert (seg.boxes[:, :2] >= 0).all() and (seg.boxes[:, 2] <= 64).all() and (seg.boxes[:, 3] <= 48).all()
    present = set(np.unique(seg.labels).tolist()) - {0}
    assert present == set(range(1, seg.num_labels + 1))  # every kept label has pixels
    for k in present:
        assert (seg.labels == k).sum() >= grounded_sam.min_area_px
    # A threshold no score reaches: no boxes, a view with no instances.
    none = grounded_sam.segment(img, ["mug"], box_threshold=1.0)
    assert none.num_labels == 0 and not none.labels.any()


# --- bad input --------------------------------------------------------------------


def test_bad_folders_and_inputs(folders: Dict[str, Path], tmp_path: Path, grounded_sam: M.GroundedSam) -> None:
    missing = tmp_path / "nowhere"
    with pytest.raises(FileNotFoundError, match=r"`path_or_model`: '.*nowhere' is not a directory"):
        M.Dinov2Features.from_pretrained(missing)
    with pytest.raises(FileNotFoundError, match=r"`sam_path`: '.*nowhere'"):
        M.GroundedSam.from_pretrained(folders["detector"], missing)
    with pytest.raises(ValueError, match=r"`detector_path`: '.*dinov2' holds a 'dinov2' model, expected 'grounding-dino'"):
        M.GroundedSam.from_pretrained(folders["dinov2"], folders["sam"])
    with pytest.raises(ValueError, match=r"`path_or_model`: '.*sam' holds a 'sam' model, expected 'dinov2'"):
        M.Dinov2Features.from_pretrained(folders["sam"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=r"`path_or_model`: '.*empty' has no config.json"):
        M.Dinov2Features.from_pretrained(empty)
    rejected = tmp_path / "rejected"
    rejected.mkdir()
    (rejected / "config.json").write_text(json.dumps({"model_type": "dinov2", "hidden_size": "wide"}))
    with pytest.raises(ValueError, match=r"`path_or_model`: '.*rejected': Dinov2Model.from_pretrained failed"):
        M.Dinov2Features.from_pretrained(rejected)
    no_processor = tmp_path / "no_processor"
    no_processor.mkdir()
    (no_processor / "config.json").write_text((folders["sam"] / "config.json").read_text())
    (no_processor / "model.safetensors").write_bytes((folders["sam"] / "model.safetensors").read_bytes())
    with pytest.raises(ValueError, match=r"`sam_path`: '.*no_processor': SamProcessor.from_pretrained failed"):
        M.GroundedSam.from_pretrained(folders["detector"], no_processor)
    with pytest.raises(TypeError, match="`model` must be a transformers Dinov2Model"):
        M.Dinov2Features(grounded_sam)
    with pytest.raises(ValueError, match="`prompts` is empty"):
        grounded_sam.segment(image(20, 20, 0), [])
    with pytest.raises(ValueError, match="`prompts` is empty"):
        M.Perception(segmenter=grounded_sam, prompts=[])
    with pytest.raises(ValueError, match=r"`prompts\[1\]` = 'a. b'"):
        grounded_sam.segment(image(20, 20, 0), ["mug", "a. b"])
    with pytest.raises(TypeError, match=r"`image` has dtype float32, expected uint8"):
        grounded_sam.segment(np.zeros((20, 20, 3), np.float32), ["mug"])
    with pytest.raises(ValueError, match=r"`image` has shape \(20, 20, 4\), expected \(H, W, 3\)"):
        grounded_sam.segment(np.zeros((20, 20, 4), np.uint8), ["mug"])
    dinov2 = M.Dinov2Features.from_pretrained(folders["dinov2"])
    with pytest.raises(TypeError, match=r"`image` has dtype float64"):
        dinov2(np.zeros((20, 20, 3)))
    with pytest.raises(ValueError, match=r"`images\[1\]` has shape \(20, 20\)"):
        dinov2.frame([np.zeros((20, 20, 3), np.uint8), np.zeros((20, 20), np.uint8)])


# --- Perception: the loaders' callbacks, association, a field -------------------


@pytest.fixture(scope="session")
def sim_frame(tmp_path_factory: pytest.TempPathFactory) -> Dict[str, Any]:
    """A Sim frame in the reference layout and, per image (by its bytes as
    the loader hands them over), the boxes and true masks of its objects."""
    sim = d3fields.Sim(seed=2)
    root = tmp_path_factory.mktemp("frame")
    d3fields.write_reference_frame(root, "0", sim.views(channels=4))
    loaded = d3fields.load_reference_frame(root, "0")
    truth: Dict[str, Any] = {}
    for (_, cam), v in zip(sim.cameras, loaded):
        labels = sim.render(cam, channels=4)["labels"]
        found, ids, masks = [], [], []
        for obj in sim.objects:
            mask = labels == obj["instance_id"]
            rows, cols = np.nonzero(mask)
            if len(cols) > 100:
                found.append([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1])
                ids.append(["shoe", "mug"].index(obj["category"]))
                masks.append(mask)
        dets = fixed(found, [0.9 - 0.1 * i for i in range(len(ids))], ids)
        truth[digest(np.round(v.color * 255).astype(np.uint8))] = (dets, np.array(masks, bool).reshape(-1, *labels.shape))
    return {"sim": sim, "root": root, "truth": truth}


def digest(rgb: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(rgb).tobytes()).hexdigest()


def test_perception_callbacks_to_field_mesh_keypoints_and_tracking(dinov2: M.Dinov2Features, sim_frame: Dict[str, Any]) -> None:
    """load_reference_frame with the Perception's callbacks (the tiny
    DINOv2; the simulator's object boxes and masks standing in for Grounding
    DINO and SAM), association into scene instances, then a field, its mesh,
    keypoints on one object and one tracking step."""
    truth = sim_frame["truth"]

    def detector(img: np.ndarray, prompts: List[str], box_t: float, text_t: float) -> M.Detections:
        return truth[digest(img)][0]

    def masks(img: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        return truth[digest(img)][1][: len(boxes)]

    p = M.Perception(features=dinov2, segmenter=M.GroundedSam(detector, masks), prompts=["shoe", "mug"])
    assert p.num_instances == M.MAX_INSTANCES + 1
    loaded = d3fields.load_reference_frame(sim_frame["root"], "0", features=p.features, labels=p.labels, num_instances=p.num_instances)
    assert len(loaded) == 4 and sorted(p.segmentations) == [0, 1, 2, 3]
    for v in loaded:
        assert v.grid_shape == (48, 64) and v.channels == 32
    views = p.associate(loaded)
    k = views[0].num_instances
    assert all(v.num_instances == k for v in views)
    assert k == 3  # the shoe and the mug, each merged across the four views
    for v, s in zip(views, (p.segmentations[i] for i in range(4))):
        assert ((v.masks > 0) == (s.labels > 0)).all()
    field = d3fields.Field(views)
    assert field.channels == 32 and field.num_instances == 3
    mesh = field.mesh(np.array([[-0.35, -0.35, -0.02], [0.35, 0.35, 0.2]], np.float32), 0.01, features="pca")
    assert mesh.num_vertices > 1000 and mesh.pca_colors.shape == (mesh.num_vertices, 3)
    assert set(np.unique(mesh.instances).tolist()) == {0, 1, 2}
    shoe = int(np.bincount(mesh.instances)[1:].argmax()) + 1
    pts = mesh.vertices[mesh.instances == shoe]
    bounds = np.array([pts.min(0) - 0.02, pts.max(0) + 0.02])
    kp = d3fields.sample_keypoints(field, shoe, bounds, count=30, seed=0)
    assert len(kp) == 30 and kp.channels == 32
    tracker = d3fields.Tracker()
    tracker.add(kp)
    (report,) = tracker.step(field)
    assert report["valid_fraction"] > 0.9 and np.linalg.norm(report["translation"]) < 0.01  # the same frame: no motion


def test_perception_views_batched_with_the_tiny_models(dinov2: M.Dinov2Features, grounded_sam: M.GroundedSam, sim_frame: Dict[str, Any]) -> None:
    """Perception.views on loaded views: one batched DINOv2 pass for the
    frame, Grounding DINO + SAM per view, associated instances."""
    loaded = d3fields.load_reference_frame(sim_frame["root"], "0")
    p = M.Perception(features=dinov2, segmenter=grounded_sam, prompts=["shoe", "mug"], box_threshold=0.0, text_threshold=0.0)
    views = p.views(loaded)
    assert len(views) == 4
    expected = dinov2.frame([np.round(v.color * 255).astype(np.uint8) for v in loaded])
    for v, f, l in zip(views, expected, loaded):
        assert v.grid_shape == (48, 64) and v.channels == 32 and v.masks.shape == (480, 640)
        np.testing.assert_allclose(v.features, f, atol=1e-5)
        np.testing.assert_array_equal(v.depth, l.depth)
    assert len({v.num_instances for v in views}) == 1
    field = d3fields.Field(views)
    assert field.mesh(step=0.02).num_vertices > 0
    # Without a segmenter: the features only, no instances.
    plain = M.Perception(features=dinov2).views(loaded)
    assert plain[0].num_instances == 1 and p.num_instances == M.MAX_INSTANCES + 1
    with pytest.raises(ValueError, match=r"`views\[0\]` has no colour"):
        p.views([d3fields.View(loaded[0].camera, loaded[0].depth, loaded[0].features, loaded[0].masks)])
