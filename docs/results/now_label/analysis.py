"""Eighth-pass analysis (run by hand, not part of the package): how much would knowing *now* help?

For every held-out window with a previous window one stride earlier, it records the
ensemble's step-0 event probabilities, the previous window's step-1 probabilities (the same
target row, seen from the older image with the actions actually driven) and the label at the
window's start. It then scores, as step-0 macro F1:
  - temporal ensembling: mixing the two predictions of the same row;
  - an oracle that adds w * onehot(label now) to the log-probabilities, w fitted per stride
    on these same windows (so an optimistic bound for any input that tells the model "now");
  - the obstacle classes as one (obstacle or not): F1, and recall split by whether the car
    is already near an obstacle at the window's start (an obstacle event that continues)
    or not (one that begins).

    PYTHONPATH=. python docs/results/now_label/analysis.py models/transformer_h10.pt data/v2/heldout120
"""

import sys

import numpy as np
import torch

from planner.models.checkpoint import load_checkpoint
from planner.learning.data import WindowDataset, WindowSpec
from planner.models.images import to_model_input
from planner.learning.metrics import classification_report
from planner.learning.shards import load_dataset
from planner.learning.windows import make_window


@torch.inference_mode()
def collect(checkpoint: str, data_dir: str, batch: int = 64) -> dict[str, np.ndarray]:
    ensemble, _ = load_checkpoint(checkpoint)
    ensemble.eval()
    horizon, size = ensemble.cfg.horizon, ensemble.cfg.image_size
    episodes = list(load_dataset(data_dir).episodes)
    dataset = WindowDataset(episodes, WindowSpec(horizon=horizon, image_size=size, seed=0))  # the strides evaluate_model draws
    windows = []
    for item, (pos, start, count) in enumerate(dataset.index.tolist()):
        stride = dataset.spec.strides[dataset._rng(item, 0).integers(count)]
        if start - stride >= 0:
            windows.append((pos, start, stride))
    out = {k: [] for k in ("true", "now", "stride", "p_now", "p_prev")}
    for b in range(0, len(windows), batch):
        inputs = {"now": ([], []), "prev": ([], [])}
        for pos, start, stride in windows[b:b + batch]:
            episode = episodes[pos]
            for key, row in (("now", start), ("prev", start - stride)):
                window = make_window(episode, row, stride, horizon, dataset.spec.strides[-1])
                inputs[key][0].append(to_model_input(dataset._image(episode, row), size))
                inputs[key][1].append(torch.from_numpy(window["actions"]))
                if key == "now":
                    out["true"].append(window["event"][0])
                    out["now"].append(int(window["event_now"]))
                    out["stride"].append(stride)
        for key, step in (("now", 0), ("prev", 1)):  # both predict row start + stride
            images, actions = (torch.stack(v) for v in inputs[key])
            out[f"p_{key}"].append(ensemble.predict_batch(images, actions).mean()["event_probs"][:, step].numpy())
    return {k: np.concatenate(v) if k.startswith("p_") else np.asarray(v) for k, v in out.items()}


def macro_f1(true: np.ndarray, pred: np.ndarray) -> float:
    return classification_report(true, pred, 9)["macro_f1"]


def report(d: dict[str, np.ndarray]) -> None:
    true, stride = d["true"], d["stride"]
    by_stride = lambda pred: " / ".join(f"{macro_f1(true[stride == k], pred[stride == k]):.3f}" for k in (1, 2, 3))
    log_now, log_prev = np.log(d["p_now"] + 1e-9), np.log(d["p_prev"] + 1e-9)
    rows = [("model, step 0", log_now.argmax(1)), ("previous window, step 1", log_prev.argmax(1)),
            ("label persistence", d["now"])]
    rows += [(f"mix {a:.1f} x step 0 + {1 - a:.1f} x previous", (a * log_now + (1 - a) * log_prev).argmax(1))
             for a in (0.3, 0.5, 0.7)]
    onehot = np.eye(9)[d["now"]]
    oracle = np.empty_like(true)
    for k in (1, 2, 3):
        r = stride == k
        scores = {w: macro_f1(true[r], (log_now[r] + w * onehot[r]).argmax(1)) for w in np.arange(0, 6.01, 0.25)}
        w = max(scores, key=scores.get)
        oracle[r] = (log_now[r] + w * onehot[r]).argmax(1)
        print(f"oracle weight at stride {k}: {w}")
    rows.append(("oracle: model + label now (weight per stride)", oracle))
    print(f"{len(true)} windows\n| prediction of the step-0 label | macro F1 | stride 1 / 2 / 3 |\n|---|---|---|")
    for name, pred in rows:
        print(f"| {name} | {macro_f1(true, pred):.3f} | {by_stride(pred)} |")
    obstacle, predicted, near_now = true < 3, log_now.argmax(1) < 3, d["now"] < 3  # classes 0-2: tree, other, human
    binary_f1 = 2 * (obstacle & predicted).sum() / (obstacle.sum() + predicted.sum())
    print(f"\nobstacle or not, step 0: F1 {binary_f1:.3f}; recall of obstacle labels by stride 1 / 2 / 3:")
    for name, now_mask in (("already near an obstacle at the start", near_now), ("not near one at the start", ~near_now)):
        recall = [predicted[obstacle & now_mask & (stride == k)].mean() for k in (1, 2, 3)]
        share = [(obstacle & now_mask & (stride == k)).sum() / (obstacle & (stride == k)).sum() for k in (1, 2, 3)]
        print(f"- {name}: recall {' / '.join(f'{r:.2f}' for r in recall)} "
              f"(share of the obstacle labels {' / '.join(f'{x:.2f}' for x in share)})")


if __name__ == "__main__":
    torch.set_num_threads(1)
    report(collect(sys.argv[1], sys.argv[2]))
