"""Checkpoints of a :class:`FlowDensity`: safetensors tensors + a JSON config.

``density.json`` holds ``{"format": "jfto-flow-density", "format_version": 1, "config":
{...}, "shapes": {...}, "smoothing": {...}}`` (the training kernel, ``FlowDensity.smoothing``);
``density.safetensors`` the velocity net (``vnet.*``), the fast net (``fnet.*``, optional)
and the phase reference (``ref.*``), whose grid sets ``n_phase``. Nothing is unpickled. A
missing file, another format version, a malformed JSON or safetensors file, wrongly typed
settings, non-finite weights, or tensors whose shapes do not match the config raise :class:`jfto_drake.errors.CheckpointError`.
"""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from jfto_drake import fileio

from jfto_drake.errors import CheckpointError

from .chart import PhaseReference
from .networks import ScalarNet, VelocityNet

FORMAT = "jfto-flow-density"
FORMAT_VERSION = 1
JSON_NAME = "density.json"
TENSORS_NAME = "density.safetensors"


def save_density(model, directory) -> None:
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    tensors = {f"vnet.{k}": v.detach().float().contiguous() for k, v in model.vnet.state_dict().items()}
    if model.fnet is not None:
        tensors.update({f"fnet.{k}": v.detach().float().contiguous() for k, v in model.fnet.state_dict().items()})
    for name in ("R_ref", "p_ref", "sigma_t", "sigma_r"):
        tensors[f"ref.{name}"] = torch.as_tensor(np.ascontiguousarray(getattr(model.ref, name)), dtype=torch.float64)
    save_file(tensors, str(d / TENSORS_NAME))
    meta = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "config": asdict(model.config),
        "has_fast": model.fnet is not None,
        "shapes": {k: list(v.shape) for k, v in tensors.items()},
        "info": {k: v for k, v in model.info.items() if isinstance(v, (int, float, str))},
        "smoothing": getattr(model, "smoothing", {}),
    }
    (d / JSON_NAME).write_text(json.dumps(meta, indent=2))


def load_density(cls, directory):
    from .model import FlowDensityCfg

    d = Path(directory)
    jpath, tpath = d / JSON_NAME, d / TENSORS_NAME
    if not jpath.is_file() or not tpath.is_file():
        raise CheckpointError(f"{d} holds no density checkpoint (need {JSON_NAME} and {TENSORS_NAME}); train one with `jfto train density`")
    todo = "retrain with `jfto train density`"
    meta = fileio.read_json(jpath, error=CheckpointError, top=dict, todo=todo)
    if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{jpath}: format {meta.get('format')!r} version {meta.get('format_version')!r}; this jfto_drake reads "
            f"{FORMAT!r} version {FORMAT_VERSION}. Retrain with `jfto train density`."
        )
    config = dict(fileio.require(meta, "config", dict, jpath, CheckpointError, todo=todo))
    # a setting of checkpoints saved before the guard was whitened: the start of the plain-radius
    # guard, which the saved fnet.guard already holds
    config.pop("fast_guard_margin", None)
    # the same for checkpoints whose guard started at a quantile of the whitened radius
    config.pop("fast_guard_quantile", None)
    config = fileio.check_config(config, FlowDensityCfg, jpath, CheckpointError)
    if not isinstance(meta.get("has_fast", False), bool):
        raise fileio.fail(CheckpointError, jpath, f"is {meta['has_fast']!r}, expected true or false",
                          field="has_fast", todo=todo)
    info = meta.get("info", {})
    if not isinstance(info, dict):
        raise fileio.fail(CheckpointError, jpath, "must be a JSON object", field="info", todo=todo)
    try:
        cfg = FlowDensityCfg(**config)
    except (TypeError, ValueError) as err:
        raise fileio.fail(CheckpointError, jpath, f"rejected ({err})", field="config", todo=todo) from None
    tensors = fileio.read_safetensors(tpath, error=CheckpointError, framework="pt", todo=todo)
    known = ("vnet.", "fnet.", "ref.") if meta.get("has_fast") else ("vnet.", "ref.")
    stray = sorted(k for k in tensors if not k.startswith(known))
    if stray:
        raise fileio.fail(CheckpointError, tpath, f"unknown tensors {stray[:3]} (a density checkpoint holds vnet.*, "
                          "ref.* and, when has_fast is true, fnet.*)", todo=todo)
    support = tensors.get("fnet.guard_support")
    support_shape = (1, 2) if support is None else tuple(support.shape[:2])
    if support is not None and (support.ndim != 3 or support.shape[2] != 6 or support.shape[0] < 1
                                or support.shape[1] < 2 or support.numel() > 10**7):
        raise fileio.fail(CheckpointError, tpath, f"has shape {tuple(support.shape)}, expected (n_demos, n_phase, 6) "
                          "with n_demos >= 1 and n_phase >= 2", field="fnet.guard_support", todo=todo)

    def build(device):
        with torch.device(device):
            vnet = VelocityNet(cfg.hidden, cfg.n_layers, cfg.n_freq)
            fnet = ScalarNet(cfg.fast_hidden, cfg.fast_layers, cfg.n_freq, *support_shape) if meta.get("has_fast") else None
        return vnet, fnet

    try:
        # the nets are first built on the meta device (shapes only, nothing allocated), so a
        # config declaring huge layers fails on the shape check instead of allocating them
        shapes_only = build("meta")
    except (RuntimeError, ValueError, TypeError, OverflowError) as err:
        raise fileio.fail(CheckpointError, jpath, f"network sizes rejected ({err})", field="config", todo=todo) from None
    curv = tensors.get("fnet.curv")
    if curv is not None and tuple(curv.shape) == (6,) and curv.dtype.is_floating_point:
        # a fast net saved with a diagonal curvature 0.1 + softplus(c): the same precision
        tensors["fnet.curv"] = torch.diag(torch.sqrt(torch.nn.functional.softplus(curv.double()))).float()
    if meta.get("has_fast") and "fnet.guard" in tensors and "fnet.guard_w" not in tensors:
        # a fast net saved before the guard was whitened: its guard is in the plain radius |z|
        tensors["fnet.guard_w"] = torch.eye(6)
    if meta.get("has_fast") and "fnet.guard" in tensors and support is None:
        # a fast net saved before the guard measured distance to the demonstrations: its guard
        # is a radius from the chart origin, a support of one path there
        tensors["fnet.guard_support"] = torch.zeros(1, 2, 6)
    for net, prefix in zip(shapes_only, ("vnet.", "fnet.")):
        if net is not None:
            _check_shapes(net, tensors, prefix, tpath)
    vnet, fnet = build("cpu")
    _load_into(vnet, tensors, "vnet.", tpath)
    if fnet is not None:
        _load_into(fnet, tensors, "fnet.", tpath)
    for k in ("R_ref", "p_ref", "sigma_t", "sigma_r"):
        if f"ref.{k}" in tensors and not tensors[f"ref.{k}"].dtype.is_floating_point:
            raise fileio.fail(CheckpointError, tpath, f"is {tensors[f'ref.{k}'].dtype}, expected floats",
                              field=f"ref.{k}", todo=todo)
    try:
        ref = PhaseReference(*(tensors[f"ref.{k}"].numpy() for k in ("R_ref", "p_ref", "sigma_t", "sigma_r")))
    except (KeyError, ValueError, TypeError, IndexError) as err:
        raise CheckpointError(f"{tpath}: phase reference missing or malformed ({err})") from err
    # the reference carries its own grid: a density fitted to arrays of any frame count has it
    # (checkpoints whose config kept the default n_phase next to another grid read the same)
    cfg.n_phase = ref.n
    R = ref.R_ref
    if np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max() > 1e-4 or np.abs(np.linalg.det(R) - 1.0).max() > 1e-4:
        raise fileio.fail(CheckpointError, tpath, "holds matrices that are not rotations", field="ref.R_ref", todo=todo)
    for k in ("sigma_t", "sigma_r"):
        if not np.all(getattr(ref, k) > 0):
            raise fileio.fail(CheckpointError, tpath, "must hold positive scales", field=f"ref.{k}", todo=todo)
    smoothing = meta.get("smoothing", {})
    if not isinstance(smoothing, dict):
        raise fileio.fail(CheckpointError, jpath, "must be a JSON object", field="smoothing", todo=todo)
    model = cls(cfg, ref, vnet, fnet)
    model.info.update(info)
    model.smoothing = smoothing
    return model


def _check_shapes(net: torch.nn.Module, tensors: dict, prefix: str, path: Path) -> dict:
    """CheckpointError unless the ``prefix`` tensors are exactly ``net``'s parameters, shape for shape."""
    expected = net.state_dict()
    for k, v in expected.items():
        key = prefix + k
        if key not in tensors:
            raise CheckpointError(f"{path}: tensor {key} missing")
        if tuple(tensors[key].shape) != tuple(v.shape):
            raise CheckpointError(f"{path}: tensor {key} has shape {tuple(tensors[key].shape)}, expected {tuple(v.shape)} from the config")
        if not tensors[key].dtype.is_floating_point:
            raise CheckpointError(f"{path}: tensor {key} is {tensors[key].dtype}, expected float weights; "
                                  "retrain with `jfto train density`")
    extra = [k for k in tensors if k.startswith(prefix) and k[len(prefix):] not in expected]
    if extra:
        raise CheckpointError(f"{path}: unexpected tensors {extra[:3]}")
    return expected


def _load_into(net: torch.nn.Module, tensors: dict, prefix: str, path: Path) -> None:
    expected = _check_shapes(net, tensors, prefix, path)
    net.load_state_dict({k: tensors[prefix + k].float() for k in expected})
