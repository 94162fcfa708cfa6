"""The harvested-sample format: write/read round trip and clear errors."""

import json
import tarfile

import numpy as np
import pytest

from splatsearch.shards import ShardWriter, decode_sample, encode_sample, expand_shards, iter_samples
from splatsearch.vcicn.synthetic import synthetic_sample


def _sample(key="obj0", views=8, size=32, seed=0):
    return synthetic_sample(np.random.default_rng(seed), key, views, size)


def test_round_trip_and_shard_naming(tmp_path):
    samples = [_sample(f"obj{i}", seed=i) for i in range(5)]
    with ShardWriter(tmp_path, max_samples=2) as w:
        for s in samples:
            w.write(s)
    assert [p.name for p in w.shards] == ["shard-000000.tar", "shard-000001.tar", "shard-000002.tar"]
    assert not list(tmp_path.glob("*.tmp"))
    names = tarfile.open(w.shards[0]).getnames()
    assert "obj0.view7.mask.png" in names and "obj0.json" in names
    back = list(iter_samples(str(tmp_path / "shard-*.tar")))
    assert [b.key for b in back] == [s.key for s in samples]
    for a, b in zip(samples, back):
        np.testing.assert_array_equal(a.renders, b.renders)
        np.testing.assert_array_equal(a.targets, b.targets)
        np.testing.assert_array_equal(a.masks, b.masks)
        np.testing.assert_array_equal(a.objects, b.objects)
        assert b.meta.object_class == a.meta.object_class and b.meta.poses.shape == (8, 4, 4)
        assert not b.masks[0].any()


def test_object_masks_are_optional_but_all_or_none():
    s = _sample("objO")
    rec = encode_sample(s)
    assert s.objects[1].any() and "view7.object.png" in rec
    older = {k: v for k, v in rec.items() if ".object." not in k}
    older.pop("sha256")
    assert decode_sample(older).objects is None  # a sample written before issue 27
    del rec["view5.object.png"]
    with pytest.raises(ValueError, match=r"objO.*7 of its 8 views have an object mask"):
        decode_sample(rec)
    s.objects = s.objects[:, :16]
    with pytest.raises(ValueError, match="objO: objects are"):
        s.validate()


def test_mask_png_is_0_255(tmp_path):
    rec = encode_sample(_sample())
    import cv2
    m = cv2.imdecode(np.frombuffer(rec["view1.mask.png"], np.uint8), cv2.IMREAD_GRAYSCALE)
    assert set(np.unique(m)) <= {0, 255} and (m == 255).any()


def test_missing_view_names_sample_and_view():
    rec = encode_sample(_sample("objX"))
    del rec["view3.mask.png"]
    with pytest.raises(ValueError, match=r"objX.*view 3.*objX\.view3\.mask\.png"):
        decode_sample(rec)


def test_mismatched_sizes_rejected():
    s = _sample("objY")
    s.masks = s.masks[:, :16, :16]
    with pytest.raises(ValueError, match="objY.*masks.*same size|objY.*share one size"):
        s.validate()
    rec = encode_sample(_sample("objZ", size=32))
    rec["view2.mask.png"] = encode_sample(_sample("objZ", size=16))["view2.mask.png"]
    with pytest.raises(ValueError, match="objZ"):
        decode_sample(rec)


def test_reference_view_must_be_unmasked_and_meta_complete():
    s = _sample("objR")
    s.masks[0, 0, 0] = True
    with pytest.raises(ValueError, match="objR.*view 0"):
        s.validate()
    rec = encode_sample(_sample("objM"))
    meta = json.loads(rec["json"])
    del meta["K"]
    rec["json"] = json.dumps(meta).encode()
    with pytest.raises(ValueError, match=r"objM.*\['K'\]"):
        decode_sample(rec)


def test_failed_write_leaves_no_partial_shard(tmp_path):
    with pytest.raises(RuntimeError):
        with ShardWriter(tmp_path) as w:
            w.write(_sample())
            raise RuntimeError("harvester crashed")
    assert list(tmp_path.iterdir()) == []


def test_missing_shards_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no shard file matches"):
        expand_shards(str(tmp_path / "shard-*.tar"))
