"""Training the grasp critic (:mod:`ranet.critic`) on a dataset's trial outcomes.

Every labelled grasp of a Jacquard-layout dataset with ``_negatives.txt`` is one example: ``_grasps.txt`` rows
held, ``_negatives.txt`` rows failed; where ``_held_fraction.txt`` counts moved re-tries of a grasp, its target is
the share of its trials that held (:meth:`ranet.critic.TrialSet.add`). The validation side is object-wise (no
object on both sides, :func:`ranet.data.split_entries`); the epoch kept is the one of the best validation AUC
(``select``: held vs failed, or, ``val_auc_retried``, the re-tried grasps by whether every trial held), and
training stops once it has not improved for ``patience`` epochs. Augmentation: the crop mirrored along the closing
direction and along the jaw (a parallel-jaw grasp and its mirror image hold alike).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace

import numpy as np
import torch
from torch import nn

from ranet.critic import CriticConfig, GraspCritic, TrialSet, finger_channel, load_critic, rgb_channels, save_critic
from ranet.data import open_dataset, split_entries
from ranet.errors import RanetError
from ranet.provenance import provenance
from ranet.ranking import rank_auc


@dataclass
class CriticTrainConfig:
    datasets: Sequence[str]
    out: str
    epochs: int = 10
    batch_size: int = 256
    lr: float = 2e-3
    weight_decay: float = 1e-4
    val_fraction: float = 0.1
    patience: int = 3
    seed: int = 0
    depth: str = "perfect_depth"
    threads: int | None = None
    init: str | None = None  # start from this critic's weights (fine-tuning on new trials)
    test: Sequence[str] = ()  # datasets scored with the kept epoch (never used to choose it)
    rgb: bool = False  # the critic reads the colour image too (CriticConfig.rgb); with a depth-only init, that one
    # gains the colour channels, their weights zero at the start (so it starts as the init scores)
    context_px: float = 0.0  # > 0: the wider depth channel (CriticConfig.context_px); an init without it gains it
    # as it gains colour (zero weights)
    select: str = "val_auc"  # the epoch kept: SELECT_BY


SELECT_BY = ("val_auc", "val_auc_retried")  # the validation AUC that chooses the epoch (see the module docstring)


def load_trials(roots: Sequence[str], depth: str = "perfect_depth", entries_filter=None,
                progress: Callable[[str], None] | None = None, rgb: bool = False) -> TrialSet:
    """Every labelled grasp (held and failed) of the Jacquard datasets ``roots`` as a :class:`TrialSet`;
    ``entries_filter(entries) -> entries`` picks the images (default: all); ``rgb``: keep the colour images."""
    trials = TrialSet()
    for root in roots:
        ds = open_dataset(root, "jacquard", depth)
        entries = entries_filter(ds.entries) if entries_filter else ds.entries
        for k, e in enumerate(entries):
            s = ds.load(e)
            trials.add(os.path.join(root, e.name), s.depth, s.grasps, s.negatives, s.rgb if rgb else None,
                       s.held_fraction)
            if progress and (k + 1) % 500 == 0:
                progress(f"read {k + 1}/{len(entries)} images of {root}")
    return trials


def split_trials(roots: Sequence[str], val_fraction: float, seed: int, depth: str = "perfect_depth",
                 progress=None, rgb: bool = False) -> tuple[TrialSet, TrialSet]:
    """(train, validation) trial sets, object-wise within each dataset (:func:`ranet.data.split_entries`)."""
    sides = tuple(load_trials(roots, depth, lambda entries, k=k: split_entries(entries, "object", seed,
                                                                                 val_fraction)[k], rgb=rgb)
                  for k in (0, 1))
    if progress:
        progress(f"{', '.join(roots)}: {len(sides[0].depths)} training images, {len(sides[1].depths)} validation "
                 "images")
    return sides


class _Examples:
    """Depth crops (float16) + openings + labels, the finger channel rebuilt per batch."""

    def __init__(self, trials: TrialSet, cfg: CriticConfig):
        if not trials.held:
            raise RanetError("no labelled grasps: the dataset has no _grasps.txt / _negatives.txt rows")
        self.depth = torch.from_numpy(trials.depth_crops(cfg))
        self.context = torch.from_numpy(trials.depth_crops(cfg.context_window())) if cfg.context_px > 0 else None
        self.rgb = torch.from_numpy(trials.rgb_crops(cfg)) if cfg.rgb else None
        self.width = np.asarray(trials.grasps, np.float64)[:, 3]
        self.held = torch.tensor(trials.held, dtype=torch.float32)
        self.target = torch.tensor(trials.target, dtype=torch.float32)  # = held where nothing was re-tried
        self.retried = np.asarray(trials.retried, bool)  # the grasps with moved re-tries
        self.cfg = cfg

    def __len__(self) -> int:
        return len(self.held)

    def batch(self, rows: np.ndarray, rng: np.random.Generator | None = None) -> torch.Tensor:
        d = self.depth[torch.from_numpy(rows)].float()
        f = torch.from_numpy(finger_channel(self.width[rows], self.cfg))
        x = torch.stack([d, f] + ([] if self.context is None else [self.context[torch.from_numpy(rows)].float()]),
                        dim=1)
        if self.rgb is not None:
            x = torch.cat([x, rgb_channels(self.rgb[torch.from_numpy(rows)])], dim=1)
        if rng is not None:  # mirror along the closing direction (x) and along the jaw (y), each half the time
            for dim in (3, 2):
                flip = torch.from_numpy(rng.random(len(rows)) < 0.5)
                x[flip] = x[flip].flip(dim)
        return x


@torch.inference_mode()
def predict(model, ex: _Examples, batch_size: int = 1024, mirrors: bool = False) -> np.ndarray:
    """P(success) of every example (``mirrors``: averaged over the mirror images, as :class:`Critic` scores);
    ``model`` is a critic network or a :class:`Critic` (an ensemble too), whose own ``mirrors`` then count."""
    from ranet.critic import Critic

    c = model if isinstance(model, Critic) else Critic(model, mirrors=mirrors)
    out = [c.probabilities(ex.batch(np.arange(i, min(i + batch_size, len(ex)))))
           for i in range(0, len(ex), batch_size)]
    return np.concatenate(out) if out else np.zeros(0)


def with_new_inputs(state: dict, old: CriticConfig, model: GraspCritic) -> dict:
    """The weights ``state`` of a critic of config ``old`` for ``model``, the same critic with more input channels
    (colour, context): the first layer's weights of the new channels are zero, everything else is copied (channel
    by name), so the two score every grasp alike."""
    new_names, old_names = model.cfg.input_names, old.input_names
    if set(old_names) >= set(new_names) or not set(old_names) <= set(new_names):
        raise RanetError(f"cannot extend a critic with inputs {', '.join(old_names)} to {', '.join(new_names)}: "
                         "the new one must read all of them and more")
    state = dict(state)
    key = "features.0.weight"
    w = torch.zeros_like(model.state_dict()[key])
    for k, name in enumerate(old_names):
        w[:, new_names.index(name)] = state[key][:, k]
    state[key] = w
    return state


def _validate(model, va: _Examples) -> tuple[float, float | None, float | None]:
    """Validation BCE (against the targets), AUC (held vs failed) and re-tried AUC of ``model``, scored with the
    mirror images as the planner scores. The re-tried AUC ranks the grasps that were re-tried
    (``_held_fraction.txt``) by whether every trial of them held: how robust, not only whether it held once
    (None without such grasps)."""
    p = predict(model, va, mirrors=True)
    eps = 1e-6
    t = va.target.numpy()
    retried = va.retried
    return (float(-np.mean(t * np.log(p + eps) + (1 - t) * np.log(1 - p + eps))), rank_auc(p, va.held.numpy() > 0.5),
            rank_auc(p[retried], t[retried] > 1 - 1e-6) if retried.any() else None)


def _plot(history: list[dict], path: str, init_auc: float | None = None, select: str = "val_auc") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax1 = plt.subplots(figsize=(6, 3.5))
    ax1.plot(ep, [h["train_loss"] for h in history], "b-o", label="train loss")
    ax1.plot(ep, [h["val_loss"] for h in history], "c-o", label="val loss")
    ax1.set_xlabel("epoch")
    ax1.set_ylabel("BCE loss")
    ax2 = ax1.twinx()
    ax2.plot(ep, [h["val_auc"] for h in history], "r-s", label="val AUC")
    if any("val_auc_retried" in h for h in history):
        ax2.plot(ep, [h.get("val_auc_retried") for h in history], "m-^", label="val AUC, re-tried")
    if init_auc is not None:  # a fine-tuning run: what its init scored on the same validation split
        ax2.axhline(init_auc, color="r" if select == "val_auc" else "m", ls=":",
                    label="init's val AUC" + ("" if select == "val_auc" else ", re-tried"))
    ax2.set_ylabel("validation AUC (held vs failed)", color="r")
    fig.legend(loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0.07, 1, 1))  # room for the legend below the epoch axis
    fig.savefig(path, dpi=100)
    plt.close(fig)


def train_critic(cfg: CriticTrainConfig, progress: Callable[[str], None] = print) -> dict:
    """Train a critic; writes ``critic.safetensors`` / ``critic.json`` (best epoch), ``metrics.json`` and
    ``training_curve.png`` into ``cfg.out``; returns the metrics."""
    if cfg.epochs < 1 or cfg.batch_size < 2 or not 0 < cfg.val_fraction < 1 or cfg.patience < 1:
        raise RanetError("epochs >= 1, batch size >= 2, 0 < val fraction < 1 and patience >= 1 are needed, got "
                         f"{cfg.epochs}, {cfg.batch_size}, {cfg.val_fraction}, {cfg.patience}")
    if cfg.select not in SELECT_BY:
        raise RanetError(f"unknown epoch selection {cfg.select!r}; valid: {', '.join(SELECT_BY)}")
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    start = load_critic(cfg.init) if cfg.init is not None else None  # a bad one fails before the data is read
    if cfg.context_px < 0:
        raise RanetError(f"context px must be >= 0 (0: no context channel), got {cfg.context_px}")
    if start is None:
        ccfg = CriticConfig(rgb=cfg.rgb, context_px=cfg.context_px)
    else:
        if cfg.context_px and start.cfg.context_px and cfg.context_px != start.cfg.context_px:
            raise RanetError(f"the init {cfg.init} has a context window of {start.cfg.context_px:g} px, not "
                             f"{cfg.context_px:g}: leave the context out to keep the init's")
        ccfg = replace(start.cfg, rgb=start.cfg.rgb or cfg.rgb, context_px=start.cfg.context_px or cfg.context_px)
    t0 = time.time()
    train_set, val_set = split_trials(cfg.datasets, cfg.val_fraction, cfg.seed, cfg.depth, progress, ccfg.rgb)
    tr, va = _Examples(train_set, ccfg), _Examples(val_set, ccfg)
    del train_set, val_set  # the crops are all training needs: let the depth images go
    progress(f"{len(tr)} training grasps ({int(tr.held.sum())} held, {int(tr.retried.sum())} re-tried), {len(va)} "
             f"validation grasps ({int(va.held.sum())} held, {int(va.retried.sum())} re-tried); crops in "
             f"{time.time() - t0:.0f} s")
    if cfg.select == "val_auc_retried" and not va.retried.any():
        raise RanetError("--select val_auc_retried needs re-tried grasps on the validation side "
                         "(a dataset made with make_dataset --repeats)")
    model = GraspCritic(ccfg)
    init_auc = None
    if start is not None:
        model.load_state_dict(with_new_inputs(start.state_dict(), start.cfg, model) if ccfg != start.cfg
                              else start.state_dict())
        init_auc = _validate(model, va)[SELECT_BY.index(cfg.select) + 1]  # the bar to beat
        progress(f"the init {cfg.init} scores validation AUC "
                 f"{'n/a' if init_auc is None else f'{init_auc:.4f}'} on this split")
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps = cfg.epochs * math.ceil(len(tr) / cfg.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, cfg.lr, total_steps=steps, pct_start=0.1)
    lossf = nn.BCEWithLogitsLoss()
    history: list[dict] = []
    best, best_epoch = -1.0, 0
    os.makedirs(cfg.out, exist_ok=True)
    for epoch in range(1, cfg.epochs + 1):
        model.train()
        order = rng.permutation(len(tr))
        total, n = 0.0, 0
        te = time.time()
        batches = [order[i:i + cfg.batch_size] for i in range(0, len(order), cfg.batch_size)]
        for b, rows in enumerate(batches):
            if len(rows) < 2:
                continue
            loss = lossf(model(tr.batch(rows, rng)), tr.target[torch.from_numpy(rows)])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(rows)
            n += len(rows)
            if (b + 1) % 200 == 0:
                progress(f"epoch {epoch} batch {b + 1}/{len(batches)} loss {total / n:.4f}")
        val_loss, auc_all, auc_retried = _validate(model, va)
        auc = auc_retried if cfg.select == "val_auc_retried" else auc_all
        row = {"epoch": epoch, "train_loss": total / max(n, 1), "val_loss": val_loss, "val_auc": auc_all,
               **({} if auc_retried is None else {"val_auc_retried": auc_retried}), "seconds": time.time() - te}
        history.append(row)
        progress(json.dumps(row))
        if best_epoch == 0 or (auc is not None and auc > best):  # the first epoch is kept even without an AUC
            best, best_epoch = (auc if auc is not None else -1.0), epoch
            save_critic(cfg.out, model, {"epoch": epoch, "val_auc": auc, "select": cfg.select,
                                         "datasets": list(cfg.datasets),
                                         "init": cfg.init, "provenance": provenance()})
        _plot(history, os.path.join(cfg.out, "training_curve.png"), init_auc, cfg.select)
        if epoch - best_epoch >= cfg.patience:
            progress(f"no better validation AUC for {cfg.patience} epochs: stopping")
            break
    metrics = {"config": {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in asdict(cfg).items()},
               "critic": asdict(ccfg), "train_grasps": len(tr), "train_held": int(tr.held.sum()),
               "train_retried": int(tr.retried.sum()), "val_retried": int(va.retried.sum()),
               "val_grasps": len(va), "val_held": int(va.held.sum()), "best_epoch": best_epoch,
               "best_val_auc": best, "init_val_auc": init_auc, "history": history, "seconds": time.time() - t0,
               "provenance": provenance()}
    if cfg.test:
        metrics["test"] = score_datasets(cfg.out, cfg.test, cfg.depth)
    with open(os.path.join(cfg.out, "metrics.json"), "w") as f:
        json.dump(metrics, f, indent=2)
    return metrics


def score_datasets(critic, roots: Sequence[str], depth: str = "perfect_depth") -> dict:
    """The critic's AUC (held vs failed) on every labelled grasp of the datasets ``roots`` (never augmented)."""
    from ranet.critic import Critic

    c = critic if isinstance(critic, Critic) else Critic(critic)
    ex = _Examples(load_trials(roots, depth, rgb=c.cfg.rgb), c.cfg)
    p = predict(c, ex)
    y = ex.held.numpy() > 0.5
    return {"datasets": list(roots), "grasps": len(ex), "held": int(y.sum()), "auc": rank_auc(p, y),
            "mean_p_held": float(p[y].mean()) if y.any() else None,
            "mean_p_failed": float(p[~y].mean()) if (~y).any() else None}
