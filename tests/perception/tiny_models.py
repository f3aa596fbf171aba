"""Tiny randomly initialised Grounding DINO / SAM / DINOv2 (nothing downloaded)."""

from __future__ import annotations

import torch

from afford.perception.markerfree import Dinov2Features, GroundingDinoDetector, SamSegmenter

VOCAB = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", "a", "cup", "mug", "teapot"]


def tiny_dino():
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(0)
    cfg = Dinov2Config(hidden_size=32, num_hidden_layers=2, num_attention_heads=2,
                       intermediate_size=64, patch_size=8, image_size=64)
    return Dinov2Features(Dinov2Model(cfg), long_side=128)


def tiny_grounding_dino():
    from transformers import (
        BertConfig,
        BertTokenizerFast,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoImageProcessor,
        GroundingDinoProcessor,
        SwinConfig,
    )

    torch.manual_seed(0)
    cfg = GroundingDinoConfig(
        backbone_config=SwinConfig(embed_dim=16, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1],
                                   window_size=7, image_size=224,
                                   out_features=["stage2", "stage3", "stage4"]),
        text_config=BertConfig(vocab_size=len(VOCAB), hidden_size=32, num_hidden_layers=1,
                               num_attention_heads=2, intermediate_size=37,
                               max_position_embeddings=64),
        d_model=32, encoder_layers=1, decoder_layers=2, encoder_ffn_dim=32, decoder_ffn_dim=32,
        encoder_attention_heads=2, decoder_attention_heads=2, num_queries=20,
        num_feature_levels=3, max_text_len=32, encoder_n_points=2, decoder_n_points=2,
    )
    tok = BertTokenizerFast(vocab={w: i for i, w in enumerate(VOCAB)})
    proc = GroundingDinoProcessor(
        image_processor=GroundingDinoImageProcessor(size={"shortest_edge": 96, "longest_edge": 128}),
        tokenizer=tok)
    return GroundingDinoDetector(GroundingDinoForObjectDetection(cfg), proc, box_threshold=0.0,
                                 text_threshold=0.0)


def tiny_sam():
    from transformers import (
        SamConfig,
        SamImageProcessor,
        SamMaskDecoderConfig,
        SamModel,
        SamProcessor,
        SamPromptEncoderConfig,
        SamVisionConfig,
    )

    torch.manual_seed(0)
    cfg = SamConfig(
        vision_config=SamVisionConfig(hidden_size=32, num_hidden_layers=1, num_attention_heads=2,
                                      intermediate_size=64, output_channels=32, image_size=128,
                                      patch_size=16, global_attn_indexes=[0], mlp_dim=64,
                                      num_pos_feats=16),
        prompt_encoder_config=SamPromptEncoderConfig(hidden_size=32, image_size=128, patch_size=16),
        mask_decoder_config=SamMaskDecoderConfig(hidden_size=32, num_hidden_layers=1,
                                                 num_attention_heads=2, mlp_dim=64,
                                                 iou_head_hidden_dim=32),
    )
    proc = SamProcessor(image_processor=SamImageProcessor(
        size={"longest_edge": 128}, pad_size={"height": 128, "width": 128}))
    return SamSegmenter(SamModel(cfg), proc)
