"""Where models run: device=auto|cpu|cuda[:N] resolved against what torch sees, the hidden member modules
moved with the ensemble, checkpoints and training state saved device-free, a GPU asked for on a machine
without one refused in one line. (No GPU exists here: the CUDA paths themselves are not run.)"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from planner_fixtures import shared_dataset
from programs import run_tool

from planner.learning.distributed import Ranks
from planner.learning.training import STATE_NAME, TrainSettings, on_cpu, train
from planner.models.config import ModelConfig
from planner.models.device import local_device, process_group_backend, resolve_device
from planner.models.ensemble import Ensemble

HAS_GPU = torch.cuda.is_available()
REPO = Path(__file__).resolve().parents[1]


def test_auto_and_cpu_resolve_to_what_torch_sees():
    expected = "cuda:0" if torch.cuda.is_available() else "cpu"
    assert resolve_device("auto") == torch.device(expected)
    assert resolve_device(" CPU ") == torch.device("cpu")


@pytest.mark.skipif(HAS_GPU, reason="this machine has a GPU: a CUDA device is not refused")
@pytest.mark.parametrize("name", ["cuda", "cuda:0", "cuda:3"])
def test_a_gpu_asked_for_without_one_names_the_key_and_why(name):
    with pytest.raises(ValueError) as refused:
        resolve_device(name, "planner.device")
    message = str(refused.value)
    assert message.startswith(f"planner.device={name}: torch sees no CUDA device")
    assert "use planner.device=cpu or planner.device=auto" in message
    if torch.version.cuda is None:
        assert "CPU-only build" in message


@pytest.mark.parametrize("name", ["gpu", "cuda:x", "tpu", ""])
def test_an_unknown_device_lists_the_choices(name):
    with pytest.raises(ValueError, match=r"device must be one of auto, cpu, cuda, cuda:N, got"):
        resolve_device(name)


def test_each_torchrun_process_takes_its_own_gpu_and_nccl_only_on_cuda():
    assert local_device(torch.device("cuda:0"), 1) == torch.device("cuda:1")
    assert local_device(torch.device("cpu"), 1) == torch.device("cpu")
    assert process_group_backend(torch.device("cuda:1")) == "nccl"
    assert process_group_backend(torch.device("cpu")) == "gloo"
    assert Ranks().local_rank == 0


def test_moving_the_ensemble_moves_its_hidden_member_modules():
    """The plain and the stacked member module are kept out of parameters(): `.to` must still reach them
    (on a GPU their buffers, such as the transformer's attention mask, would otherwise stay on the CPU)."""
    cfg = ModelConfig(
        kind="transformer", horizon=4, image_size=(24, 40), embed_dim=16, num_layers=1, num_heads=2
    )
    ensemble = Ensemble(cfg, 2).to("meta")  # a device of no memory: any tensor left behind stays "cpu"
    assert ensemble.device == torch.device("meta")
    for module in (ensemble, ensemble.base, ensemble.stacked):
        tensors = [*module.parameters(), *module.buffers()]
        assert tensors and {t.device.type for t in tensors} == {"meta"}
    masks = [name for name, _ in ensemble.stacked.named_buffers() if name.endswith("mask")]
    assert masks  # the attention mask is among the buffers checked


def test_on_cpu_keeps_the_structure_of_an_optimizer_state():
    state = {
        "state": {0: {"step": torch.tensor(3.0), "exp_avg": [torch.ones(2)], "pair": (torch.zeros(1), 2)}},
        "param_groups": [{"lr": 0.1, "params": [0]}],
    }
    moved = on_cpu(state)["state"][0]
    assert isinstance(moved["exp_avg"], list) and isinstance(moved["pair"], tuple) and moved["pair"][1] == 2
    assert torch.equal(moved["step"], torch.tensor(3.0)) and torch.equal(moved["exp_avg"][0], torch.ones(2))
    assert on_cpu(state)["param_groups"] == [{"lr": 0.1, "params": [0]}]


def test_training_records_its_device_and_writes_files_any_device_loads(tmp_path):
    cfg = ModelConfig(kind="lstm", horizon=4, image_size=(24, 40), embed_dim=16)
    settings = TrainSettings(
        data_dir=str(shared_dataset()),
        model=cfg,
        ensemble_size=2,
        epochs=1,
        batch_size=8,
        samples_per_epoch=16,
        num_workers=0,
        threads=1,
        progress=False,
        device="auto",
    )
    result = train(settings, tmp_path)
    saved = torch.load(result.checkpoint, weights_only=True)  # no map_location: the tensors must be CPU ones
    assert saved["info"]["device"] == resolve_device("auto").type
    assert {t.device.type for t in saved["weights"].values()} == {"cpu"}
    state = torch.load(tmp_path / STATE_NAME, weights_only=True)
    steps = [
        v for s in state["optimizer"]["state"].values() for v in s.values() if isinstance(v, torch.Tensor)
    ]
    assert steps and {t.device.type for t in steps} == {"cpu"}


@pytest.mark.skipif(HAS_GPU, reason="this machine has a GPU: a CUDA device is not refused")
@pytest.mark.parametrize(
    ("tool", "overrides", "fragment"),
    [
        ("train", ["data_dir=/nonexistent", "device=cuda"], "device=cuda: torch sees no CUDA device"),
        (
            "drive",
            ["planner=sampling", "planner.device=cuda:1"],
            "planner.device=cuda:1: torch sees no CUDA device",
        ),
    ],
)
def test_the_tools_refuse_a_gpu_they_cannot_have_in_one_line(tmp_path, tool, overrides, fragment):
    proc = run_tool(f"tools.{tool}", *overrides, f"hydra.run.dir={tmp_path}", cwd=REPO)
    assert proc.returncode == 2, proc.stderr[-1500:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"tools.{tool}: error: ") and fragment in lines[0], lines
