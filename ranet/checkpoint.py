"""Checkpoints: ``model.safetensors`` (weights) + ``config.json`` (model config, normalisation, training info).

Nothing is ever unpickled. Loading a missing, corrupt or mismatched checkpoint raises :class:`RanetError`
with a message that says what is wrong.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn

from ranet.data import INPUTS, Normalization
from ranet.errors import RanetError
from ranet.jsonio import finite_or_null
from ranet.model import RanetConfig, build_model
from ranet.provenance import provenance

WEIGHTS_NAME = "model.safetensors"
CONFIG_NAME = "config.json"
CHECKPOINT_FORMAT = "ranet-checkpoint"
CHECKPOINT_VERSION = 1
DEFAULT_CHECKPOINT = str(Path(__file__).resolve().parent / "weights" / "ranet_rgbd.safetensors")


@dataclass
class Checkpoint:
    model: nn.Module
    config: RanetConfig
    normalization: Normalization
    training: dict = field(default_factory=dict)
    weights_path: str = ""


def checkpoint_sha256(path: str | os.PathLike | None) -> str:
    """sha256 (hex) of a checkpoint's weights file (run folder, ``.safetensors`` or None: the default): what ties
    a result to the exact weights that produced it."""
    import hashlib

    weights, _ = resolve_paths(path)
    h = hashlib.sha256()
    try:
        with open(weights, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        raise RanetError(f"cannot read checkpoint {weights!r}: {exc.strerror}") from None
    return h.hexdigest()


def resolve_paths(path: str | os.PathLike | None) -> tuple[str, str]:
    """(weights, config) paths for a run folder, a ``.safetensors`` file or ``None`` (the default)."""
    if path is None:
        path = DEFAULT_CHECKPOINT
        if not os.path.isfile(path):
            raise RanetError(f"the default checkpoint {path} is missing; train one with "
                             "`python -m pipelines.train --dataset DIR --out runs/NAME` and pass "
                             "--checkpoint runs/NAME")
    path = os.fspath(path)
    if os.path.isdir(path):
        weights = os.path.join(path, WEIGHTS_NAME)
    else:
        weights = path
    if not os.path.isfile(weights):
        what = "is not a file" if os.path.exists(weights) else "does not exist"
        raise RanetError(f"checkpoint {weights!r} {what} (expected a run folder holding "
                         f"{WEIGHTS_NAME} or a .safetensors file)")
    folder = os.path.dirname(weights)
    stem = os.path.basename(weights)[: -len(".safetensors")] if weights.endswith(".safetensors") else ""
    candidates = [os.path.join(folder, CONFIG_NAME)]
    if stem and stem != "model":
        candidates.insert(0, os.path.join(folder, f"{stem}.json"))
    for cfg in candidates:
        if os.path.isfile(cfg):
            return weights, cfg
    raise RanetError(f"checkpoint {weights!r} has no {CONFIG_NAME} next to it")


def save_checkpoint(out_dir: str | os.PathLike, model: nn.Module, normalization: Normalization,
                    training: dict | None = None, weights_name: str = WEIGHTS_NAME,
                    config_name: str = CONFIG_NAME) -> str:
    """Write weights and config into ``out_dir`` atomically (temp file + rename); return the weights path."""
    os.makedirs(out_dir, exist_ok=True)
    config: RanetConfig = model.config
    tensors = {k: v.detach().to("cpu", torch.float32).contiguous() if v.is_floating_point()
               else v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    training = training or {}
    meta = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "model": config.to_dict(),
            "normalization": normalization.to_dict(), "training": training,
            "provenance": training.get("provenance") or provenance(precision=training.get("precision"))}
    weights = os.path.join(out_dir, weights_name)
    cfg_path = os.path.join(out_dir, config_name)
    try:  # both files written in full before either replaces the previous checkpoint
        save_file(tensors, weights + ".tmp", metadata={"format": CHECKPOINT_FORMAT})
        with open(cfg_path + ".tmp", "w") as f:
            json.dump(finite_or_null(meta), f, indent=2, allow_nan=False)
    except (OSError, SafetensorError) as exc:
        for tmp in (weights + ".tmp", cfg_path + ".tmp"):
            with contextlib.suppress(OSError):
                os.remove(tmp)
        raise RanetError(f"cannot write checkpoint {weights!r} (disk full or file too large?): {exc}; "
                         "the previous checkpoint is kept") from None
    os.replace(weights + ".tmp", weights)
    os.replace(cfg_path + ".tmp", cfg_path)
    return weights


def read_config(cfg_path: str) -> tuple[RanetConfig, Normalization, dict]:
    try:
        with open(cfg_path) as f:
            meta = json.load(f)
    except (OSError, ValueError) as exc:
        raise RanetError(f"checkpoint config {cfg_path!r} is not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT or "model" not in meta:
        raise RanetError(f"{cfg_path!r} is not a ranet checkpoint config (format {CHECKPOINT_FORMAT!r})")
    try:
        config = RanetConfig.from_dict(meta["model"])
        norm = Normalization.from_dict(meta.get("normalization", {}))
    except RanetError as exc:
        raise RanetError(f"checkpoint config {cfg_path!r}: {exc}") from None
    if INPUTS[norm.input] != config.in_channels:
        raise RanetError(f"checkpoint config {cfg_path!r}: normalization input {norm.input!r} has "
                         f"{INPUTS[norm.input]} channels, the model takes {config.in_channels}")
    training = meta.get("training", {})
    return config, norm, training if isinstance(training, dict) else {}


def load_state(weights: str) -> dict[str, torch.Tensor]:
    try:
        return load_file(weights)
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise RanetError(f"checkpoint {weights!r} is corrupt or not a safetensors file: {exc}") from None


def load_weights_into(model: nn.Module, state: dict[str, torch.Tensor], weights: str) -> None:
    """Strict load with a readable error for missing / unexpected / mis-shaped tensors."""
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [f"{k}: file {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
              for k in own if k in state and state[k].shape != own[k].shape]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing (e.g. {missing[0]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected (e.g. {unexpected[0]})")
        if shapes:
            parts.append(f"{len(shapes)} with the wrong shape (e.g. {shapes[0]})")
        raise RanetError(f"checkpoint {weights!r} does not match its config: " + ", ".join(parts))
    model.load_state_dict({k: v.to(own[k].dtype) for k, v in state.items()})


def load_checkpoint(path: str | os.PathLike | None = None) -> Checkpoint:
    """Load a run folder or ``.safetensors`` file (``None``: :data:`DEFAULT_CHECKPOINT`); model in eval mode."""
    weights, cfg_path = resolve_paths(path)
    config, norm, training = read_config(cfg_path)
    model = build_model(config)
    load_weights_into(model, load_state(weights), weights)
    model.eval()
    return Checkpoint(model, config, norm, training, weights)


def save_optimizer(path: str, optimizer: torch.optim.Optimizer) -> None:
    """Adam-style optimizer state as safetensors (tensors) + JSON in the metadata (hyper-parameters)."""
    sd = optimizer.state_dict()
    tensors = {}
    for idx, st in sd["state"].items():
        for k, v in st.items():
            t = v if torch.is_tensor(v) else torch.tensor(v)
            tensors[f"{idx}.{k}"] = t.detach().cpu().contiguous()
    save_file(tensors, path + ".tmp", metadata={"param_groups": json.dumps(sd["param_groups"])})
    os.replace(path + ".tmp", path)


def load_optimizer(path: str, optimizer: torch.optim.Optimizer) -> None:
    from safetensors import safe_open

    try:
        with safe_open(path, framework="pt") as f:
            groups = json.loads(f.metadata()["param_groups"])
            state: dict[int, dict] = {}
            for key in f.keys():
                idx, name = key.split(".", 1)
                state.setdefault(int(idx), {})[name] = f.get_tensor(key)
        optimizer.load_state_dict({"state": state, "param_groups": groups})
    except (SafetensorError, OSError, ValueError, KeyError, RuntimeError) as exc:
        raise RanetError(f"optimizer state {path!r} is corrupt or does not match the model: {exc}") from None
