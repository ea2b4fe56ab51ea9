"""Tiny random-weight Dinov2, Grounding DINO and SAM folders, written with
``save_pretrained`` (nothing downloaded), for the model tests and for
``examples/python/perceive_and_fuse.py``.

    python3 crates/d3fields-py/tests/tiny_models.py OUT_DIR   # OUT_DIR/{dinov2,detector,sam}

Grounding DINO's text side needs a BERT tokenizer: the vocabulary is written
here, with ``[CLS]``, ``[SEP]``, ``.`` and ``?`` at BERT's ids 101, 102, 1012
and 1029, which the model hard-codes (``GroundingDinoModel.special_tokens``)
to split the prompt into phrases.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Dict, Sequence

#: Words of the tiny vocabulary after the special tokens.
WORDS = ["mug", "shoe", "box", "cup", "red", "blue", "a", "the", "table", "t", "block", "-"]


def bert_vocab(words: Sequence[str] = WORDS) -> list:
    """BERT's special-token layout (ids 0, 100–103, 1012, 1029), then `words`."""
    vocab = ["[PAD]"] + [f"[unused{i}]" for i in range(1, 100)] + ["[UNK]", "[CLS]", "[SEP]", "[MASK]"]
    while len(vocab) < 1012:
        vocab.append(f"[unused{len(vocab)}]")
    vocab.append(".")
    while len(vocab) < 1029:
        vocab.append(f"[unused{len(vocab)}]")
    vocab.append("?")
    return vocab + list(words)


def write_dinov2(folder: Path, seed: int = 0, image_size: int = 56) -> Path:
    """A 2-layer, 32-channel Dinov2Model with 14-px patches."""
    import torch
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(seed)
    config = Dinov2Config(
        hidden_size=32, num_hidden_layers=2, num_attention_heads=2, mlp_ratio=2, patch_size=14, image_size=image_size
    )
    model = Dinov2Model(config).eval()
    # Random layer scales and biases, so that every parameter matters in the
    # comparisons (they are initialised to constants).
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("lambda1") or name.endswith("bias") or "layernorm" in name or "norm" in name:
                p.copy_(torch.randn_like(p) * 0.5 + (1.0 if name.endswith("weight") else 0.0))
    model.save_pretrained(folder)
    return folder


def write_grounding_dino(folder: Path, seed: int = 0) -> Path:
    """A 1-encoder-layer, 2-decoder-layer Grounding DINO (d_model 32) with a
    tiny swin backbone and BERT, its processor (images resized to 64 px on the
    short side) and the tokenizer of :func:`bert_vocab`."""
    import torch
    from transformers import (
        BertTokenizer,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoImageProcessorPil,
        GroundingDinoProcessor,
    )

    torch.manual_seed(seed)
    folder.mkdir(parents=True, exist_ok=True)
    vocab = bert_vocab()
    vocab_file = folder / "vocab.txt"
    vocab_file.write_text("\n".join(vocab) + "\n", encoding="utf-8")
    tokenizer = BertTokenizer(vocab=str(vocab_file))
    config = GroundingDinoConfig(
        backbone_config=dict(
            model_type="swin", embed_dim=16, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1], window_size=4,
            image_size=64, out_features=["stage2", "stage3", "stage4"],
        ),
        text_config=dict(
            model_type="bert", vocab_size=len(vocab), hidden_size=32, num_hidden_layers=1, num_attention_heads=2,
            intermediate_size=64, max_position_embeddings=64,
        ),
        d_model=32, encoder_layers=1, decoder_layers=2, encoder_ffn_dim=64, decoder_ffn_dim=64,
        encoder_attention_heads=2, decoder_attention_heads=2, num_queries=20, max_text_len=32,
        encoder_n_points=2, decoder_n_points=2,
    )
    model = GroundingDinoForObjectDetection(config).eval()
    model.save_pretrained(folder)
    image_processor = GroundingDinoImageProcessorPil(size={"shortest_edge": 64, "longest_edge": 96})
    GroundingDinoProcessor(image_processor=image_processor, tokenizer=tokenizer).save_pretrained(folder)
    return folder


def write_sam(folder: Path, seed: int = 0) -> Path:
    """A 2-layer SAM (32 channels, 256-px input, 16-px patches) and its processor."""
    import torch
    from transformers import SamConfig, SamImageProcessorPil, SamModel, SamProcessor

    torch.manual_seed(seed)
    config = SamConfig(
        vision_config=dict(
            hidden_size=32, num_hidden_layers=2, num_attention_heads=2, output_channels=32, global_attn_indexes=[1],
            window_size=4, image_size=256, patch_size=16, mlp_dim=64, num_pos_feats=16,
        ),
        prompt_encoder_config=dict(hidden_size=32, image_embedding_size=16, image_size=256),
        mask_decoder_config=dict(hidden_size=32, num_attention_heads=2, mlp_dim=64, iou_head_hidden_dim=32),
    )
    SamModel(config).eval().save_pretrained(folder)
    image_processor = SamImageProcessorPil(size={"longest_edge": 256}, pad_size={"height": 256, "width": 256})
    SamProcessor(image_processor=image_processor).save_pretrained(folder)
    return folder


def write_all(root: Path) -> Dict[str, Path]:
    """root/dinov2, root/detector, root/sam."""
    return {
        "dinov2": write_dinov2(root / "dinov2"),
        "detector": write_grounding_dino(root / "detector"),
        "sam": write_sam(root / "sam"),
    }


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit("usage: tiny_models.py OUT_DIR")
    for name, path in write_all(Path(sys.argv[1])).items():
        print(f"{name}: {path}")
