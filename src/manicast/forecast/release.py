"""Import the paper's released checkpoints into self-describing manicast checkpoints.

The public ManiCast release (github.com/portal-cornell/manicast, folder ``model_checkpoints``) ships
five PyTorch state dicts of its STS-GCN, about 174 KB each: ``base`` (pre-trained on AMASS),
``scratch``, ``finetuned``, ``manicast`` and ``manicastW`` (trained on the real CoMaD episodes).
They are bare ``state_dict`` files: no architecture, joint set, rate or frame is stored with them.

The release's network is the architecture of :class:`~manicast.forecast.stsgcn.STSGCN` with its
default config (7 joints, 10 -> 25 frames at 25 Hz, channels 3 -> 64 -> 32 -> 64 -> 3, four 3x3
temporal CNN layers); only the parameter names differ::

    release                               manicast STSGCN
    st_gcnns.{i}.gcn.A      (T, J, J)     encoder.{i}.graph.spatial     (T, J_in, J_out)
    st_gcnns.{i}.gcn.T      (J, T, T)     encoder.{i}.graph.temporal    (J, T_in, T_out)
    st_gcnns.{i}.tcn.{k}.*                encoder.{i}.mix.{k}.*         (1x1 conv, BatchNorm)
    st_gcnns.{i}.residual.{k}.*           encoder.{i}.residual.{k}.*
    st_gcnns.{i}.prelu.weight             encoder.{i}.act.weight
    txcnns.{i}.block.{k}.*                decoder.{i}.block.{k}.*       (3x3 conv, BatchNorm)
    prelus.{i}.weight                     decoder.{i}.act.weight

The release applies ``T`` over time (``'nctv,vtq->ncqv'``) and then ``A`` over joints
(``'nctv,tvw->nctw'``); our graph convolution multiplies by the product of the same two tensors,
``M[(t, j), (s, k)] = T[j, t, s] * A[s, j, k]``, which is the same map, so the tensors are copied
unchanged (``tests/forecast/test_forecast_release.py`` checks the outputs against the two einsums).

The release's input is ``(N, 3, T_hist, J)`` and its output ``(N, T_fut, 3, J)``; ours are
``(B, T_hist, J, 3)`` and ``(B, T_fut, J, 3)``: the same numbers, permuted. Positions are metres in
the CoMaD file frame, relative to ``WaistLBack`` at the last observed frame, with no rotation:
exactly our windows with ``heading="none"``.
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from manicast.conventions import MODEL_RATE_HZ
from manicast.forecast.checkpoint import CHECKPOINT_FORMAT, CheckpointMetadata, save_checkpoint
from manicast.forecast.stsgcn import STSGCN, STSGCNConfig
from manicast.skeleton import FORECAST_JOINTS

logger = logging.getLogger(__name__)

#: The release's five files: our recipe name -> (file name in the release, what it is, data it saw).
RELEASE_FILES: dict[str, tuple[str, str, str]] = {
    "base": ("base", "pre-trained on AMASS (the Base of the fine-tuned models)", "AMASS"),
    "scratch": ("scratch", "trained on CoMaD from random weights", "CoMaD (real episodes)"),
    "finetuned": ("finetuned", "Base fine-tuned on CoMaD (maximum likelihood)", "CoMaD (real episodes)"),
    "manicast": (
        "manicast",
        "Base fine-tuned on CoMaD with transition windows up-sampled (ManiCast)",
        "CoMaD (real episodes)",
    ),
    "manicast-w": (
        "manicastW",
        "ManiCast with the wrist joints up-weighted in the loss (ManiCast-W)",
        "CoMaD (real episodes)",
    ),
}
#: Recipes accepted by :func:`import_release` (``--recipe`` of ``manicast import release``).
RELEASE_RECIPES: tuple[str, ...] = tuple(RELEASE_FILES)

#: The release's network, as an :class:`STSGCNConfig` (the defaults: the paper's model).
RELEASE_CONFIG = STSGCNConfig()

#: Our parameter names -> the release's, as ordered (pattern, replacement) rules.
_RENAMES: tuple[tuple[str, str], ...] = (
    (r"^encoder\.(\d+)\.graph\.spatial$", r"st_gcnns.\1.gcn.A"),
    (r"^encoder\.(\d+)\.graph\.temporal$", r"st_gcnns.\1.gcn.T"),
    (r"^encoder\.(\d+)\.mix\.(\d+)\.(\w+)$", r"st_gcnns.\1.tcn.\2.\3"),
    (r"^encoder\.(\d+)\.residual\.(\d+)\.(\w+)$", r"st_gcnns.\1.residual.\2.\3"),
    (r"^encoder\.(\d+)\.act\.weight$", r"st_gcnns.\1.prelu.weight"),
    (r"^decoder\.(\d+)\.block\.(\d+)\.(\w+)$", r"txcnns.\1.block.\2.\3"),
    (r"^decoder\.(\d+)\.act\.weight$", r"prelus.\1.weight"),
)

#: The key whose shape ``(T_hist, J, J)`` gives the joint count and history of a release file.
_PROBE_KEY = "st_gcnns.0.gcn.A"

_IMPORT_HINT = "manicast import release FILE --recipe {} --out CKPT".format("|".join(RELEASE_RECIPES))


def release_key(key: str) -> str:
    """The release's name of one of our :class:`STSGCN` state-dict keys.

    Raises:
        ValueError: for a key no rule maps (the model's modules were renamed).
    """
    for pattern, replacement in _RENAMES:
        if re.match(pattern, key):
            return re.sub(pattern, replacement, key)
    raise ValueError(f"STSGCN state_dict key {key!r} has no name in the ManiCast release layout")


def release_key_map(config: STSGCNConfig = RELEASE_CONFIG) -> dict[str, str]:
    """Release key -> our key, for every entry of ``STSGCN(config).state_dict()``."""
    return {release_key(k): k for k in STSGCN(config).state_dict()}


def looks_like_release_state(obj: Any) -> bool:
    """Whether ``obj`` (what ``torch.load`` returned) is a raw state dict in the release's layout."""
    if not isinstance(obj, Mapping) or not obj:
        return False
    keys = [k for k in obj if isinstance(k, str)]
    return any(k.startswith("st_gcnns.") for k in keys) and any(k.startswith("txcnns.") for k in keys)


def release_state_to_stsgcn(state: Mapping[str, Any], source: str = "release state_dict") -> STSGCN:
    """Our :class:`STSGCN` holding the weights of a release state dict (strict: every key, every shape).

    Args:
        state: release key -> tensor, e.g. ``torch.load("model_checkpoints/base")``.
        source: what the state came from (a file name), named in errors.

    Returns:
        The model in eval mode on the CPU; it maps ``(B, 10, 7, 3)`` waist-relative metres to
        ``(B, 25, 7, 3)`` metres.

    Raises:
        ValueError: naming the key, when a key is missing or extra, a value is not a tensor, a shape or
            the joint count (7, :data:`~manicast.skeleton.FORECAST_JOINTS`) does not fit, or a weight
            is not finite.
    """
    if not isinstance(state, Mapping):
        raise ValueError(f"{source}: expected a state dict (key -> tensor), found {type(state).__name__}")
    if state.get("format") == CHECKPOINT_FORMAT:
        raise ValueError(f"{source}: is already a manicast checkpoint; load it directly, no import needed")
    config = RELEASE_CONFIG
    _check_release_probe(state, config, source)
    mapping = release_key_map(config)
    _check_release_keys(state, mapping, source)
    model = STSGCN(config)
    own = model.state_dict()
    ours = {key: _release_tensor(state[theirs], own[key], theirs, source) for theirs, key in mapping.items()}
    model.load_state_dict(ours, strict=True)
    return model.eval()


def _check_release_probe(state: Mapping[str, Any], config: STSGCNConfig, source: str) -> None:
    """Refuse a release state whose spatial adjacency is for another joint count or history.

    Raises:
        ValueError: naming :data:`_PROBE_KEY`, its shape and what the release expects.
    """
    probe = state.get(_PROBE_KEY)
    if isinstance(probe, torch.Tensor) and probe.ndim == 3:
        frames, joints = int(probe.shape[0]), int(probe.shape[-1])
        if joints != config.joints:
            raise ValueError(
                f"{source}: {_PROBE_KEY}: a (T_hist, J, J) spatial adjacency for {joints} joints "
                f"(shape {tuple(probe.shape)}); the release forecasts J = {config.joints} joints "
                f"({', '.join(FORECAST_JOINTS)})"
            )
        if frames != config.history:
            raise ValueError(
                f"{source}: {_PROBE_KEY}: a spatial adjacency for T_hist = {frames} frames "
                f"(shape {tuple(probe.shape)}); the release observes {config.history} frames (0.4 s at 25 Hz)"
            )


def _check_release_keys(state: Mapping[str, Any], mapping: Mapping[str, str], source: str) -> None:
    """Refuse a release state with a key missing from, or extra to, ``mapping`` (release key -> ours).

    Raises:
        ValueError: naming the first missing (then the first extra) key and how many there are.
    """
    missing = [k for k in mapping if k not in state]
    if missing:
        raise ValueError(
            f"{source}: state_dict.{missing[0]}: expected in a ManiCast release file, found absent "
            f"({len(missing)} key(s) missing)"
        )
    extra = sorted(str(k) for k in state if k not in mapping)
    if extra:
        raise ValueError(
            f"{source}: state_dict.{extra[0]}: not a parameter of the ManiCast release network "
            f"({len(extra)} extra key(s))"
        )


def _release_tensor(value: Any, want: torch.Tensor, theirs: str, source: str) -> torch.Tensor:
    """Release value ``theirs`` checked against our entry ``want``, as a CPU tensor of ``want``'s dtype.

    Raises:
        ValueError: naming the key, when the value is not a tensor, its shape differs, or a floating
            point entry is not floating point or not finite.
    """
    if not isinstance(value, torch.Tensor):
        raise ValueError(f"{source}: state_dict.{theirs}: expected a tensor, found {type(value).__name__}")
    if tuple(value.shape) != tuple(want.shape):
        raise ValueError(
            f"{source}: state_dict.{theirs}: expected shape {tuple(want.shape)}, found {tuple(value.shape)}"
        )
    if want.is_floating_point():
        if not value.is_floating_point():
            raise ValueError(f"{source}: state_dict.{theirs}: expected floating point, found {value.dtype}")
        if not bool(torch.isfinite(value).all()):
            raise ValueError(f"{source}: state_dict.{theirs}: holds non-finite values")
    return value.detach().to(device="cpu", dtype=want.dtype)


def read_release_state(path: str | Path) -> dict[str, torch.Tensor]:
    """The raw state dict of a release file (read with ``weights_only=True``: no code runs).

    Raises:
        FileNotFoundError: if the file does not exist.
        ValueError: if it is not a readable PyTorch file holding a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such release checkpoint file")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # unpickling errors come in many types
        raise ValueError(f"{path}: not a readable PyTorch state dict ({type(err).__name__}: {err})") from None
    if not isinstance(state, Mapping):
        raise ValueError(f"{path}: expected a state dict (key -> tensor), found {type(state).__name__}")
    return dict(state)


def sha256_of(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def release_metadata(path: str | Path, recipe: str, sha256: str) -> dict[str, Any]:
    """Checkpoint metadata of an imported release file (see :class:`CheckpointMetadata`).

    ``extra["release"]`` records the source: file name, absolute path, SHA-256, the release's name of
    the model and the data it was trained on. ``seed`` and ``epoch`` are ``-1``: the release does
    not say.
    """
    recipe = _check_recipe(recipe)
    release_name, description, trained_on = RELEASE_FILES[recipe]
    path = Path(path)
    return {
        "joints": FORECAST_JOINTS,
        "model_rate_hz": MODEL_RATE_HZ,
        "history": RELEASE_CONFIG.history,
        "horizon": RELEASE_CONFIG.horizon,
        "heading": "none",
        "normalisation": "none",
        "recipe": recipe,
        "data_path": f"ManiCast release: {trained_on}",
        "seed": -1,
        "epoch": -1,
        "extra": {
            "release": {
                "file": str(path.resolve()),
                "file_name": path.name,
                "sha256": sha256,
                "release_model": release_name,
                "description": description,
                "trained_on": trained_on,
                "frame": "CoMaD file frame, metres, relative to WaistLBack at the last observed frame",
                "repository": "https://github.com/portal-cornell/manicast",
            }
        },
    }


def import_release(path: str | Path, recipe: str, out: str | Path, *, overwrite: bool = False) -> Path:
    """Convert a release file into a self-describing manicast checkpoint.

    Args:
        path: a release state dict, e.g. ``model_checkpoints/base`` of the ManiCast repository.
        recipe: which model it is: ``base``, ``scratch``, ``finetuned``, ``manicast`` or ``manicast-w``.
        out: checkpoint file to write (parent directories are created).
        overwrite: replace ``out`` if it exists (refused by default).

    Returns:
        The path written; :func:`manicast.forecast.registry.load_forecaster`, ``eval forecast``,
        ``eval plan`` and ``train --init`` read it like any other checkpoint.

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        ValueError: for an unknown recipe, an existing ``out``, or a file that does not fit the
            release layout (naming the key; see :func:`release_state_to_stsgcn`).
    """
    recipe = _check_recipe(recipe)
    path, out = Path(path), Path(out)
    if out.exists() and not overwrite:
        raise ValueError(
            f"{out}: out: exists already; choose another --out, or replace it (--force, overwrite=True)"
        )
    if out.exists() and out.resolve() == path.resolve():
        raise ValueError(f"{out}: out: is the release file itself; choose another --out")
    model = release_state_to_stsgcn(read_release_state(path), source=str(path))
    digest = sha256_of(path)
    written = save_checkpoint(out, model, release_metadata(path, recipe, digest))
    logger.debug("imported release %s (%s, sha256 %s) -> %s", path, recipe, digest[:12], written)
    return written


def release_source(metadata: CheckpointMetadata) -> dict[str, Any] | None:
    """The ``extra["release"]`` record of a checkpoint imported from the release, else ``None``.

    Lets reports say which Base a family came from (``"ManiCast release base (AMASS), sha256 ..."``).
    """
    record = metadata.extra.get("release") if isinstance(metadata.extra, Mapping) else None
    return dict(record) if isinstance(record, Mapping) else None


def describe_origin(metadata: CheckpointMetadata) -> str:
    """One line saying where a checkpoint's weights came from, for reports.

    ``"ManiCast release base (AMASS), sha256 83244adc1928"`` for an imported file;
    ``"manicast base, trained on data/corpus (seed 0)"`` for one of ours.
    """
    source = release_source(metadata)
    recipe = metadata.recipe or "checkpoint"
    if source is not None:
        sha = str(source.get("sha256", ""))[:12]
        return f"ManiCast release {recipe} ({source.get('trained_on', 'unknown data')}), sha256 {sha}"
    data = metadata.data_path or "unrecorded data"
    return f"manicast {recipe}, trained on {data} (seed {metadata.seed})"


def raw_release_hint(path: str | Path) -> str:
    """The error text for a raw release file handed where a manicast checkpoint is expected."""
    return (
        f"{path}: format: a raw ManiCast release state dict (keys st_gcnns.*, txcnns.*), not a manicast "
        f"checkpoint; import it first: {_IMPORT_HINT.replace('FILE', str(path), 1)}"
    )


def _check_recipe(recipe: str) -> str:
    key = str(recipe).strip().lower()
    if key not in RELEASE_FILES:
        raise ValueError(f"recipe: expected one of {list(RELEASE_RECIPES)}, found {recipe!r}")
    return key
