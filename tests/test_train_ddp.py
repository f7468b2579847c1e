"""Training across processes: two gloo ranks on the CPU train the model one process trains with the
same global batch (loss history and weights equal to float rounding) and resume a one-process run;
rank 0 alone writes; tools.train under torchrun."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from planner_fixtures import shared_dataset
from test_planner_training import tiny

from planner.learning.distributed import RankBatches, Ranks
from planner.learning.training import train
from planner.models.checkpoint import read_checkpoint

ROOT = Path(__file__).resolve().parents[1]
# Summing a batch's loss in two halves rounds differently from one sum. Over these 10 AdamW steps
# the weights drift apart by 1e-7 at most (measured 8e-8) and the losses by 2e-7 relative, except
# the attention's qkv biases: a key bias shifts every logit of a query alike, so its gradient is
# zero but for rounding, and Adam turns that noise into steps of up to lr (measured 7e-4 apart).
WEIGHT_ATOL, LOSS_RTOL = 1e-6, 1e-5
STEPS, LR = 10, 1e-3
ROUNDING_ONLY = "attn.qkv.bias"
# 4 full batches of 8 and a last one of 4 (2 per rank): 5 steps an epoch, one of them short
SETTINGS = {"epochs": 2, "samples_per_epoch": 36, "batch_size": 8, "lr": LR}


def _rank(rank: int, store: str, data: str, out: str) -> None:
    """One training process: a fresh run into its own folder, then the resumption of a one-process run."""
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(
        Path(out) / f"torch_cache_{rank}"
    )  # a spawned rank skips atexit
    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=2)
    torch.set_num_threads(1)
    try:
        train(tiny(data, **SETTINGS), Path(out) / f"fresh_rank{rank}")
        train(tiny(data, **SETTINGS), Path(out) / "resumed")
    finally:
        dist.destroy_process_group()


def assert_close_weights(a: Path, b: Path) -> None:
    """Every weight of two checkpoints within WEIGHT_ATOL; those with a rounding-only gradient within Adam's reach."""
    wa, wb = read_checkpoint(a)["weights"], read_checkpoint(b)["weights"]
    assert wa.keys() == wb.keys()
    for name in wa:
        tolerance = STEPS * LR if name.endswith(ROUNDING_ONLY) else WEIGHT_ATOL
        assert float((wa[name] - wb[name]).abs().max()) < tolerance, name


@pytest.mark.slow
def test_two_processes_train_the_one_process_model_and_resume_a_one_process_run(tmp_path):
    data = str(shared_dataset())
    single = train(tiny(data, **SETTINGS), tmp_path / "single")
    train(tiny(data, **{**SETTINGS, "epochs": 1}), tmp_path / "resumed")  # one process, then two resume it
    mp.spawn(_rank, args=(str(tmp_path / "store"), data, str(tmp_path)), nprocs=2, join=True)
    fresh, resumed = tmp_path / "fresh_rank0", tmp_path / "resumed"
    assert not list((tmp_path / "fresh_rank1").iterdir())  # rank 1 wrote no checkpoint, state or TensorBoard
    assert (fresh / "tb").is_dir() and (fresh / "ensemble_best.pt").is_file()
    for run in (fresh, resumed):
        info = read_checkpoint(run / "ensemble.pt")["info"]
        assert info["epoch"] == 2
        assert_close_weights(run / "ensemble.pt", single.checkpoint)
        for mine, one in zip(info["history"], single.history, strict=True):
            assert mine.keys() == one.keys()  # validation too, on rank 0
            assert mine == pytest.approx(one, rel=LOSS_RTOL)
    one_process_weights = read_checkpoint(single.checkpoint)["weights"]
    assert any(
        not torch.equal(v, read_checkpoint(fresh / "ensemble.pt")["weights"][k])
        for k, v in one_process_weights.items()
    )  # the ranks really summed partial batches


def test_rank_batches_split_each_global_batch_and_drop_a_tail_shorter_than_the_ranks():
    order = list(range(11))  # batches of 4: [0..3], [4..7], [8, 9, 10]
    shares = [list(RankBatches(order, 4, Ranks(rank, 2))) for rank in (0, 1)]
    assert shares == [[[0, 2], [4, 6], [8, 10]], [[1, 3], [5, 7], [9]]]
    assert list(RankBatches(order, 4, Ranks())) == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10]]
    assert list(RankBatches(list(range(9)), 4, Ranks(1, 2))) == [[1, 3], [5, 7]]  # tail [8] is one index
    assert (
        len(RankBatches(list(range(9)), 4, Ranks(0, 2))) == 2 and len(RankBatches(order, 4, Ranks(1, 2))) == 3
    )


@pytest.mark.slow
def test_torchrun_trains_with_tools_train_and_refuses_a_batch_it_cannot_split(tmp_path):
    data = shared_dataset()
    args = [
        sys.executable,  # torchrun of this interpreter: its venv need not be active
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc_per_node=2",
        "-m",
        "tools.train",
        f"data_dir={data}",
        "model=lstm",
        "horizon=4",
        "ensemble.size=2",
        "samples_per_epoch=16",
        "model.image_size=[24,40]",
        "threads=1",
        "num_workers=0",
        "epochs=1",
        "progress=false",
    ]
    (tmp_path / "tmp").mkdir()  # torchrun leaves its torchelastic_* log folder in the temp dir
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(tmp_path / "tmp")}
    ok = subprocess.run(
        [*args, "batch_size=8", f"hydra.run.dir={tmp_path / 'run'}"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ok.returncode == 0, ok.stderr[-2000:]
    assert ok.stdout.count("checkpoint written to") == 1  # rank 0 reports
    assert (tmp_path / "run" / "train.log").read_text().count("epoch 1/1: train/total=") == 1
    assert read_checkpoint(tmp_path / "run" / "ensemble.pt")["info"]["epoch"] == 1
    odd = subprocess.run(
        [*args, "batch_size=7", f"hydra.run.dir={tmp_path / 'odd'}"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert odd.returncode != 0
    assert (
        "tools.train: error: batch_size must be a multiple of the number of processes (2), got 7"
        in odd.stderr
    )
    assert not (tmp_path / "odd" / "ensemble.pt").exists()
