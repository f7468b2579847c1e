"""Training across processes (torchrun): the process group, each rank's share of a batch, and the
all-reduces that make the ranks' steps one step on the global batch.

Gradients are summed by hand rather than through DistributedDataParallel: the global batch's loss
needs its bootstrap-weight sums all-reduced before the backward pass anyway (each member's loss is a
weighted mean over the whole batch), rank 0 validates alone with the plain module, and the summed
gradients and the logged loss terms then travel in one all-reduce per step.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import torch
import torch.distributed as dist
from torch.utils.data import Sampler

from planner.learning.losses import LossWeights, member_losses
from planner.models.device import local_device, process_group_backend


@dataclass(frozen=True)
class Ranks:
    """This process's place among the training processes (one process: rank 0 of 1)."""

    rank: int = 0
    world: int = 1
    local_world: int = 1  # processes on this machine, which share its cores (or its GPUs)
    local_rank: int = 0  # this process among them: its GPU, cuda:<local_rank>, when training on CUDA

    @property
    def main(self) -> bool:
        """The process that writes checkpoints, logs and TensorBoard."""
        return self.rank == 0


def current() -> Ranks:
    """The ranks of the initialised process group, or a single process when there is none."""
    if not dist.is_available() or not dist.is_initialized():
        return Ranks()
    world = dist.get_world_size()
    return Ranks(
        dist.get_rank(),
        world,
        int(os.environ.get("LOCAL_WORLD_SIZE", world)),
        int(os.environ.get("LOCAL_RANK", dist.get_rank())),
    )


@contextmanager
def process_group_from_env(device: torch.device | None = None) -> Iterator[Ranks]:
    """Join the process group torchrun describes (WORLD_SIZE > 1) for the block, then leave it.

    Training on CUDA: nccl, each process on its own GPU (cuda:<LOCAL_RANK>); on the CPU: gloo.
    """
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or dist.is_initialized():
        yield current()
        return
    device = device or torch.device("cpu")
    if device.type == "cuda":
        torch.cuda.set_device(local_device(device, int(os.environ.get("LOCAL_RANK", "0"))))
    dist.init_process_group(process_group_backend(device))
    try:
        yield current()
    finally:
        dist.destroy_process_group()


class IndexSampler(Protocol):
    """What RankBatches draws from: a sized iterable of dataset indices (a torch Sampler with a length)."""

    def __iter__(self) -> Iterator[int]: ...

    def __len__(self) -> int: ...


class RankBatches(Sampler[list[int]]):
    """Global batches of `batch_size` indices in `sampler`'s order, each cut to this rank's share
    (every `world`-th index from `rank`), so the ranks' batches together are the one-process batch.

    A last batch with fewer indices than ranks is dropped (every rank must take a step).
    """

    def __init__(self, sampler: IndexSampler, batch_size: int, ranks: Ranks) -> None:
        self.sampler, self.batch_size, self.ranks = sampler, batch_size, ranks

    def __iter__(self) -> Iterator[list[int]]:
        batch: list[int] = []
        for index in self.sampler:
            batch.append(int(index))
            if len(batch) == self.batch_size:
                yield batch[self.ranks.rank :: self.ranks.world]
                batch = []
        if len(batch) >= self.ranks.world:
            yield batch[self.ranks.rank :: self.ranks.world]

    def __len__(self) -> int:
        full, rest = divmod(len(self.sampler), self.batch_size)
        return full + int(rest >= self.ranks.world)


def global_ensemble_loss(
    terms: dict, sample_weights: torch.Tensor, weights: LossWeights
) -> tuple[torch.Tensor, dict]:
    """This rank's share of the global batch's loss (losses.ensemble_loss over all ranks' samples):
    each member's weighted sum over this rank's samples divided by its weight (and label) sums over every rank."""
    member = member_losses(terms, sample_weights, weights, all_reduce=dist.all_reduce)
    return member["total"].sum(), member


def sum_gradients(
    parameters: list[torch.nn.Parameter], member_terms: dict[str, torch.Tensor]
) -> dict[str, float]:
    """Sum the gradients and the per-member loss terms over the ranks (one all-reduce); returns the
    global batch's mean loss terms, as losses.ensemble_loss reports them."""
    grads = [p.grad for p in parameters if p.grad is not None]
    names = list(member_terms)
    terms = torch.stack([member_terms[k].detach() for k in names])
    flat = torch.cat([g.flatten() for g in grads] + [terms.flatten()])
    dist.all_reduce(flat)
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()
    summed = flat[offset:].view_as(terms)
    return {k: float(row.mean()) for k, row in zip(names, summed)}
