"""Encoders from local transformers checkpoints: a tiny random model saved to a folder and loaded by path."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from splatsearch.perception import make_encoder

transformers = pytest.importorskip("transformers")

_VISION = dict(hidden_size=32, intermediate_size=37, num_hidden_layers=2, num_attention_heads=4, image_size=32,
               patch_size=8)


def _images():
    return np.random.default_rng(0).integers(0, 255, size=(2, 40, 48, 3), dtype=np.uint8)


def _reference(vision_model, images, image_size):
    from splatsearch.perception.hf_encoders import _PooledEncoder

    return _PooledEncoder(vision_model, image_size).encode(images)


def test_blip2_vision_weights_are_loaded_not_left_random(tmp_path):
    torch.manual_seed(0)
    cfg = transformers.Blip2Config(
        vision_config=_VISION,
        qformer_config=dict(hidden_size=32, num_hidden_layers=1, num_attention_heads=4, intermediate_size=37,
                            encoder_hidden_size=32),
        text_config=dict(model_type="opt", hidden_size=32, num_hidden_layers=1, ffn_dim=37, num_attention_heads=4,
                         vocab_size=99, word_embed_proj_dim=32, max_position_embeddings=64),
        num_query_tokens=4)
    full = transformers.Blip2Model(cfg).eval()
    full.save_pretrained(tmp_path)
    enc = make_encoder("blip2", str(tmp_path))
    for k, v in full.vision_model.state_dict().items():
        torch.testing.assert_close(enc.model.state_dict()[k], v)
    e = enc.encode(_images())
    np.testing.assert_allclose(e, _reference(full.vision_model, _images(), 32), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, rtol=1e-5)


def test_clip_vision_loads_from_a_folder(tmp_path):
    torch.manual_seed(0)
    model = transformers.CLIPVisionModel(transformers.CLIPVisionConfig(**_VISION)).eval()
    model.save_pretrained(tmp_path)
    e = make_encoder("clip", str(tmp_path)).encode(_images())
    assert e.shape == (2, 32)
    np.testing.assert_allclose(e, _reference(model, _images(), 32), atol=1e-5)


@pytest.mark.parametrize("name", ["blip2", "clip"])
def test_missing_or_wrong_folder_is_a_clear_error(tmp_path, name):
    with pytest.raises(ValueError, match="checkpoint folder"):
        make_encoder(name, None)
    with pytest.raises(ValueError, match="no config.json"):
        make_encoder(name, str(tmp_path / "absent"))
    (tmp_path / "config.json").write_text('{"model_type": "bert"}')
    with pytest.raises(ValueError, match="'bert' checkpoint"):
        make_encoder(name, str(tmp_path))


def test_efficient_loftr_loads_from_a_folder_and_counts_matches(tmp_path):
    """E(a, b) is the count of the model's own mutual matches whose score passes the threshold, read here from
    its raw outputs on the same grey 256 px inputs (a random model's coarse threshold 0 lets matches form)."""
    import cv2

    torch.manual_seed(0)
    cfg = transformers.EfficientLoFTRConfig(
        stage_num_blocks=[1, 1, 1, 1], out_features=[8, 8, 16, 32], stage_stride=[2, 1, 2, 2], hidden_size=32,
        num_attention_layers=1, num_attention_heads=8, num_key_value_heads=8, intermediate_size=64,
        fine_fusion_dims=[32, 16, 8], fine_matching_slice_dim=4, coarse_matching_threshold=0.0)
    saved = transformers.EfficientLoFTRForKeypointMatching(cfg).eval()
    saved.save_pretrained(tmp_path)
    from splatsearch.perception import make_matcher
    from splatsearch.perception.loftr import EfficientLoftrMatcher

    m = make_matcher("efficient_loftr", str(tmp_path))
    for k, v in saved.state_dict().items():
        torch.testing.assert_close(m.model.state_dict()[k], v)
    a, b = _images()

    def grey(im):
        return cv2.cvtColor(cv2.resize(im, (256, 256), interpolation=cv2.INTER_AREA), cv2.COLOR_RGB2GRAY) / 255.0

    with torch.no_grad():
        out = saved(pixel_values=torch.tensor(np.stack([grey(a), grey(b)]), dtype=torch.float32)[None, :, None])
    matched, scores = out.matches[0, 0] > -1, out.matching_scores[0, 0]
    for threshold in (0.0, float(scores[matched].median()), 1.0):
        want = int((matched & (scores > threshold)).sum())
        assert EfficientLoftrMatcher(str(tmp_path), threshold=threshold).correspondences(a, b) == want
    assert EfficientLoftrMatcher(str(tmp_path), threshold=0.0).correspondences(a, b) > 0
    with pytest.raises(ValueError, match="not EfficientLoFTR"):
        (tmp_path / "config.json").write_text('{"model_type": "clip"}')
        make_matcher("efficient_loftr", str(tmp_path))


def test_sam_segments_box_prompts_from_a_folder(tmp_path):
    torch.manual_seed(0)
    cfg = transformers.SamConfig(
        vision_config=dict(image_size=64, patch_size=8, hidden_size=32, output_channels=16, num_hidden_layers=2,
                           num_attention_heads=4, global_attn_indexes=[1], window_size=4, mlp_dim=64, num_pos_feats=8),
        prompt_encoder_config=dict(image_size=64, patch_size=8, hidden_size=16, mask_input_channels=4),
        mask_decoder_config=dict(hidden_size=16, num_hidden_layers=2, num_attention_heads=2, mlp_dim=32,
                                 iou_head_hidden_dim=16))
    saved = transformers.SamModel(cfg).eval()
    saved.save_pretrained(tmp_path)
    from splatsearch.perception import Detection, make_segmenter
    from splatsearch.task import Observation

    seg = make_segmenter("sam", str(tmp_path))
    for k, v in saved.state_dict().items():
        torch.testing.assert_close(seg.model.state_dict()[k], v)
    rgb = _images()[0]
    obs = Observation(rgb, np.ones(rgb.shape[:2], np.float32), np.eye(4), np.eye(3), 0, False)
    dets = [Detection("chair", 0.9, (2, 3, 30, 25)), Detection("tv", 0.8, (20, 10, 48, 40))]
    out = seg.segment(obs, dets)
    assert len(out) <= 2 and all(d.mask.shape == (40, 48) and d.mask.dtype == bool and d.mask.any() for d in out)
    assert seg.segment(obs, []) == []


def test_owlv2_detects_with_a_local_tokenizer_and_model(tmp_path):
    import json

    torch.manual_seed(0)
    words = ["a</w>", "photo</w>", "of</w>", "chair</w>", "tv</w>"]
    # id 0 is "!" as in CLIP's vocabulary: OWL treats a query whose first id is 0 as padding
    vocab = {"!": 0, "<|startoftext|>": 1, "<|endoftext|>": 2, **{w: i + 3 for i, w in enumerate(words)}}
    (tmp_path / "vocab.json").write_text(json.dumps(vocab))
    (tmp_path / "merges.txt").write_text("#version: 0.2\n")
    transformers.CLIPTokenizer(str(tmp_path / "vocab.json"), str(tmp_path / "merges.txt")).save_pretrained(tmp_path)
    cfg = transformers.Owlv2Config(
        text_config=dict(vocab_size=len(vocab), hidden_size=32, intermediate_size=37, num_hidden_layers=1,
                         num_attention_heads=4, max_position_embeddings=16, bos_token_id=1, eos_token_id=2),
        vision_config=dict(hidden_size=32, intermediate_size=37, num_hidden_layers=1, num_attention_heads=4,
                           image_size=64, patch_size=16), projection_dim=32)
    transformers.Owlv2ForObjectDetection(cfg).save_pretrained(tmp_path)
    from splatsearch.perception import make_detector
    from splatsearch.task import Observation

    det = make_detector("owlv2", str(tmp_path))
    det.threshold = 0.0  # random weights: keep every patch's best query
    rgb = _images()[0]
    out = det.detect(Observation(rgb, np.ones((40, 48), np.float32), np.eye(4), np.eye(3), 0, False), ["chair", "tv"])
    assert 1 <= len(out) <= 16
    for d in out:
        x0, y0, x1, y1 = d.box
        assert d.category in ("chair", "tv") and 0 <= x0 < x1 <= 48 and 0 <= y0 < y1 <= 40
