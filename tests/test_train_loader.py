"""The training loader: shapes, view-0 reference, determinism, exact skipping on resume."""

import pytest
import torch

from splatsearch.vcicn.data import SequenceTransform, make_train_loader, make_validation_batches
from splatsearch.vcicn.synthetic import write_synthetic_shards


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    root = tmp_path_factory.mktemp("shards")
    write_synthetic_shards(root, 10, size=64, samples_per_shard=4)
    return str(root / "shard-*.tar")


def _take(loader, n):
    it = iter(loader)
    return [next(it) for _ in range(n)]


def _same(a, b):
    return a["key"] == b["key"] and all(torch.equal(a[k], b[k]) for k in ("targets", "inputs", "masks"))


def test_batches_are_sequences_with_unmasked_reference(shards):
    tf = SequenceTransform(32, 8, mask_dilation=1, random_mask_prob=0.5)
    (batch,) = _take(make_train_loader(shards, tf, 3, 0), 1)
    assert batch["targets"].shape == (3, 8, 3, 32, 32) and batch["masks"].shape == (3, 8, 1, 32, 32)
    assert batch["targets"].min() >= -1 and batch["targets"].max() <= 1
    assert (batch["masks"][:, 0] == 0).all() and batch["masks"][:, 1:].sum() > 0
    assert len(batch["prompts"]) == 3 and batch["prompts"][0].startswith("a photo of")
    (plain,) = _take(make_train_loader(shards, SequenceTransform(64, 8), 1, 0), 1)
    holes = plain["masks"].expand_as(plain["inputs"]) > 0
    assert (plain["inputs"][holes] == -1).all()  # the input is the render: missing pixels are black
    assert not torch.equal(plain["inputs"], plain["targets"])


def test_seeded_and_resumable_with_two_workers(shards):
    tf = SequenceTransform(32, 8, random_mask_prob=0.5, seed=3)
    ref = _take(make_train_loader(shards, tf, 2, 2, seed=3), 8)
    again = _take(make_train_loader(shards, tf, 2, 2, seed=3), 8)
    assert all(_same(a, b) for a, b in zip(ref, again))
    for skip in (1, 5):
        resumed = _take(make_train_loader(shards, tf, 2, 2, seed=3, skip_batches=skip), 8 - skip)
        assert all(_same(a, b) for a, b in zip(ref[skip:], resumed))
    other = _take(make_train_loader(shards, tf, 2, 2, seed=4), 8)
    assert not all(_same(a, b) for a, b in zip(ref, other))


def test_processes_get_disjoint_slices(shards):
    tf = SequenceTransform(32, 8)
    keys = [set(sum((b["key"] for b in _take(make_train_loader(shards, tf, 1, 0, shuffle_buffer=1, rank=r,
                                                                  world_size=2), 5)), [])) for r in (0, 1)]
    assert keys[0] and keys[1] and not keys[0] & keys[1]


def test_too_few_views_and_validation_batches(shards):
    batches = make_validation_batches(shards, SequenceTransform(32, 8), 4, 2)
    assert len(batches) == 2 and batches[0]["key"][0].endswith("000000")
    with pytest.raises(ValueError, match="fewer than --num_views"):
        make_validation_batches(shards, SequenceTransform(32, 12), 1, 1)


def test_object_masks_cover_the_object_beyond_view_0_only():
    """--object_mask_prob 1: in views 1.. the (dilated) object is masked, so only view 0 shows it; at 0 the
    masks are the harvested ones; a sample without object masks is one error naming it."""
    import numpy as np

    from splatsearch.errors import UserError
    from splatsearch.vcicn.data import to_sequence
    from splatsearch.vcicn.synthetic import synthetic_sample

    sample = synthetic_sample(np.random.default_rng(0), "objM", 8, 32)
    seq = lambda prob, s=sample: to_sequence(s, SequenceTransform(32, 8, object_mask_prob=prob,  # noqa: E731
                                                                  object_mask_dilation=1), np.random.default_rng(0))
    covered, plain = seq(1.0)["masks"][:, 0].bool().numpy(), seq(0.0)["masks"][:, 0].bool().numpy()
    assert not covered[0].any() and sample.objects[0].any()  # view 0: the unmasked reference
    assert covered[1:][sample.objects[1:]].all()  # every object pixel beyond view 0 is missing
    assert (covered & ~plain).sum() > (sample.objects[1:] & ~plain[1:]).sum()  # the dilation's ring too
    assert np.array_equal(plain, sample.masks)
    sample.objects = None
    with pytest.raises(UserError, match="objM has no object masks.*--object_mask_prob 0"):
        seq(0.5)
    assert np.array_equal(seq(0.0)["masks"][:, 0].bool().numpy(), plain)
