"""Training loader: a webdataset pipeline over harvested shards (``splatsearch.shards`` format).

shards (reshuffled per epoch) -> tar records -> shuffle buffer -> this worker's slice -> decode, resize,
masks -> tensors. Every random choice is seeded by ``seed`` and the sample's position in the stream,
so the stream is the same for a given (seed, processes, workers), and a resumed run skips exactly the
batches it had consumed without decoding them.
"""

from __future__ import annotations

import itertools
import logging
import math
import random
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import webdataset as wds
from torch.utils.data import DataLoader, get_worker_info

from splatsearch.errors import UserError
from splatsearch.shards import BadShardError, HarvestedSample, decode_sample, expand_shards, iter_samples, shard_samples

logger = logging.getLogger(__name__)


@dataclass
class SequenceTransform:
    """Harvested sample -> training sequence (one dict of tensors, see :func:`to_sequence`)."""

    resolution: int
    num_views: int = 8
    mask_dilation: int = 0
    random_mask_prob: float = 0.0
    target_masked_prob: float = 0.0
    seed: int = 0
    object_mask_prob: float = 0.0
    object_mask_dilation: int = 4

    def __call__(self, record: dict) -> dict:
        try:
            sample = decode_sample(record)
        except ValueError as e:
            raise BadShardError.of(record.get("__url__", "?"), str(e)) from None
        if sample.num_views < self.num_views:
            raise UserError(f"sample {sample.key} has {sample.num_views} views, fewer than --num_views "
                             f"{self.num_views}; lower --num_views or re-harvest")
        rng = np.random.default_rng([self.seed, record["__index__"]])
        return to_sequence(sample, self, rng)


def to_sequence(sample: HarvestedSample, tf: SequenceTransform, rng: np.random.Generator) -> dict:
    """-> ``targets``, ``inputs`` (F, 3, R, R) in [-1, 1]; ``masks`` (F, 1, R, R) {0, 1}; ``prompts``; ``key``."""
    n, r = tf.num_views, tf.resolution
    targets = np.stack([_resize(v, r, cv2.INTER_AREA) for v in sample.targets[:n]])
    renders = np.stack([_resize(v, r, cv2.INTER_AREA) for v in sample.renders[:n]])
    masks = np.stack([_resize(m.astype(np.uint8), r, cv2.INTER_NEAREST) for m in sample.masks[:n]]) > 0
    masks = _dilate(masks, tf.mask_dilation)
    for i in range(1, n):
        if rng.random() < tf.random_mask_prob:
            masks[i] |= _random_rectangle(rng, r)
    if tf.object_mask_prob > 0:
        masks[1:] |= object_masks(sample, tf, rng)[1:]
    masks[0] = False  # view 0: the unmasked reference
    inputs = targets if rng.random() < tf.target_masked_prob else renders
    to_t = lambda a: torch.from_numpy(np.ascontiguousarray(a)).permute(0, 3, 1, 2).float() / 127.5 - 1  # noqa: E731
    return {"targets": to_t(targets), "inputs": to_t(inputs), "masks": torch.from_numpy(masks)[:, None].float(),
            "prompts": sample.meta.prompt, "key": sample.key}


class ShardErrors:
    """A webdataset handler for unreadable shards and samples: ``fail`` raises :class:`BadShardError`
    naming the shard and the fix; ``skip`` warns with a running count and goes on (as webdataset's
    ``warn_and_continue``). Other errors (a wrong setting) are raised either way."""

    POLICIES = ("fail", "skip")

    def __init__(self, policy: str = "fail"):
        if policy not in self.POLICIES:
            raise UserError(f"--bad_shards must be one of {self.POLICIES}, got {policy!r}")
        self.policy, self.skipped = policy, 0

    def __call__(self, exn: Exception) -> bool:
        """For the tar stages, where any error is the shard's (webdataset appends the shard's path)."""
        if not isinstance(exn, BadShardError):
            shard = next((a for a in reversed(exn.args) if isinstance(a, str) and a.endswith(".tar")), "?")
            exn = BadShardError.of(shard, f"{type(exn).__name__}: {exn.args[0] if exn.args else exn}")
        return self.decoded(exn)

    def decoded(self, exn: Exception) -> bool:
        """For the decoding stage: only a :class:`BadShardError` is the data's fault."""
        if self.policy == "fail" or not isinstance(exn, BadShardError):
            raise exn
        self.skipped += 1
        logger.warning(f"skipped unreadable data ({self.skipped} so far in this loader): {exn.problem}")
        return True


def view_size_warning(shards: list[str], resolution: int) -> str | None:
    """A warning when the first sample's views are not ``resolution`` px: they are resized to it, and a
    model trained on upsampled views learns to draw what was never in the data. None when they agree."""
    try:
        sample = next(iter_samples(shards[:1]), None)
    except UserError:  # an unreadable sample: the loader reports it, under --bad_shards
        return None
    size = None if sample is None else sample.renders.shape[1]
    if size is None or size == resolution:
        return None
    return (f"training at {resolution} px on views of {size} px ({shards[0]}): they are "
            f"{'up' if size < resolution else 'down'}sampled; harvest at {resolution} px "
            f"(--set agent.nvsm.image_size={resolution}) or train with --resolution {size}")


def readable_shards(spec: str | list[str], policy: str = "fail") -> tuple[list[str], int]:
    """The shards of ``spec`` whose tar index reads, and how many samples they hold; an unreadable one
    raises (``policy`` "fail") or is left out with a warning ("skip")."""
    errors, kept, samples = ShardErrors(policy), [], 0
    paths = expand_shards(spec)
    for path in paths:
        try:
            samples += shard_samples(path)
            kept.append(path)
        except BadShardError as e:
            errors.decoded(e)
    if len(kept) < len(paths):
        logger.warning(f"left out {len(paths) - len(kept)} of {len(paths)} shards (--bad_shards skip)")
    if not kept:
        raise BadShardError(f"no readable shard in {spec}; run `splatsearch datagen check` on its folder")
    return kept, samples


def make_train_loader(shards: str | list[str], transform: SequenceTransform, batch_size: int, num_workers: int,
                      shuffle_buffer: int = 64, seed: int = 0, rank: int = 0, world_size: int = 1,
                      skip_batches: int = 0, bad_shards: str = "fail") -> DataLoader:
    """Endless loader of batches (B sequences) for process ``rank`` of ``world_size``.

    ``skip_batches``: batches this process already consumed (resume); skipped before decoding.
    ``bad_shards``: :class:`ShardErrors` policy for data that cannot be read.
    """
    paths = expand_shards(shards)
    workers = max(num_workers, 1)
    errors = ShardErrors(bad_shards)
    pipeline = wds.DataPipeline(
        _EpochShards(paths, seed), wds.tarfile_to_samples(handler=errors), _Shuffle(shuffle_buffer, seed),
        _Slice(rank, world_size, workers, skip_batches, batch_size), wds.map(transform, handler=errors.decoded))
    return DataLoader(pipeline, batch_size=batch_size, num_workers=num_workers,
                      persistent_workers=num_workers > 0, prefetch_factor=4 if num_workers > 0 else None)


def make_validation_batches(shards: str | list[str], transform: SequenceTransform, batch_size: int,
                            max_batches: int, bad_shards: str = "fail") -> list:
    """The first ``max_batches`` batches of the validation shards, in file order (decoded once)."""
    errors = ShardErrors(bad_shards)
    records = wds.DataPipeline(wds.SimpleShardList(expand_shards(shards)), wds.tarfile_to_samples(handler=errors),
                               _Slice(0, 1, 1, 0, 1), wds.map(transform, handler=errors.decoded))
    loader = DataLoader(records, batch_size=batch_size, num_workers=0)
    return list(itertools.islice(loader, max_batches))


class _EpochShards:
    """Stage: ``{"url": path}`` forever, shard order reshuffled per epoch with (seed, epoch)."""

    def __init__(self, paths: list[str], seed: int):
        self.paths, self.seed = paths, seed

    def __call__(self):
        for epoch in itertools.count():
            order = np.random.default_rng([self.seed, epoch]).permutation(len(self.paths))
            yield from ({"url": self.paths[i]} for i in order)


class _Shuffle:
    """Stage: shuffle buffer with a seeded RNG; identical in every worker and process."""

    def __init__(self, bufsize: int, seed: int):
        self.bufsize, self.seed = bufsize, seed

    def __call__(self, src):
        rng, buf = random.Random(self.seed), []
        for record in src:
            buf.append(record)
            if len(buf) >= self.bufsize:
                yield buf.pop(rng.randrange(len(buf)))
        while buf:
            yield buf.pop(rng.randrange(len(buf)))


class _Slice:
    """Stage: keep every n-th record for this (process, worker) slot; number them; skip consumed ones.

    The DataLoader takes batches from its workers in turn, starting with worker 0. Batch k of an
    uninterrupted run came from worker k % W; a run resumed after ``skip_batches`` starts at batch
    ``skip_batches``, so its worker w plays the part of worker (w + skip_batches) % W, which had made
    ceil((skip_batches - role) / W) of the skipped batches.
    """

    def __init__(self, rank: int, world_size: int, workers: int, skip_batches: int, batch_size: int):
        self.rank, self.world_size, self.workers = rank, world_size, workers
        self.skip_batches, self.batch_size = skip_batches, batch_size

    def __call__(self, src):
        info = get_worker_info()
        role = ((info.id if info is not None else 0) + self.skip_batches) % self.workers
        slot, slots = self.rank * self.workers + role, self.world_size * self.workers
        skip = max(0, math.ceil((self.skip_batches - role) / self.workers)) * self.batch_size
        kept = (dict(r, __index__=j) for j, r in enumerate(src) if j % slots == slot)
        yield from itertools.islice(kept, skip, None)


def to_device(batch: dict, device: torch.device) -> dict:
    """Move a batch's tensors to ``device`` (prompts and keys stay lists)."""
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def _resize(img: np.ndarray, size: int, interp: int) -> np.ndarray:
    return img if img.shape[:2] == (size, size) else cv2.resize(img, (size, size), interpolation=interp)


def object_masks(sample: HarvestedSample, tf: SequenceTransform, rng: np.random.Generator) -> np.ndarray:
    """(F, R, R) bool: each view's object mask (dilated by ``tf.object_mask_dilation`` px) with probability
    ``tf.object_mask_prob``, else empty; the object then shows only where it was not masked."""
    if sample.objects is None:
        raise UserError(f"sample {sample.key} has no object masks, which --object_mask_prob needs: harvest it again "
                        "(harvests store them; older and imported samples do not) or set --object_mask_prob 0")
    n, r = tf.num_views, tf.resolution
    objects = np.stack([_resize(m.astype(np.uint8), r, cv2.INTER_NEAREST) for m in sample.objects[:n]]) > 0
    return _dilate(objects, tf.object_mask_dilation) & (rng.random(n) < tf.object_mask_prob)[:, None, None]


def _dilate(masks: np.ndarray, px: int) -> np.ndarray:
    """(F, R, R) bool masks grown by ``px`` pixels (a square kernel); unchanged for 0."""
    if px <= 0:
        return masks
    kernel = np.ones((2 * px + 1,) * 2, np.uint8)
    return np.stack([cv2.dilate(m.astype(np.uint8), kernel) > 0 for m in masks])


def _random_rectangle(rng: np.random.Generator, size: int) -> np.ndarray:
    mask = np.zeros((size, size), bool)
    h, w = rng.integers(size // 8, size // 2 + 1, 2)
    y, x = rng.integers(0, size - h + 1), rng.integers(0, size - w + 1)
    mask[y:y + h, x:x + w] = True
    return mask
