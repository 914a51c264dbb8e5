"""Self-describing forecaster checkpoints.

A checkpoint is one ``torch.save`` file holding plain data only (loaded with ``weights_only=True``, so
opening one never runs code from the file)::

    {"format": "manicast-forecaster", "format_version": 1,
     "metadata": {...CheckpointMetadata fields...}, "state_dict": {...}}

The metadata says everything needed to rebuild and use the model without the command that made it:
the architecture and its config, the joint set, the model rate, history and horizon, the heading
convention of the windows, the input normalisation, the recipe and its resolved training config, the
data it saw (path and a content fingerprint), the seed and the package version. No git state is read.

The paper's released state dicts carry none of this; :mod:`manicast.forecast.release` imports them
(``manicast import release``), and handing one here raw is an error that says so.

Architectures are looked up by name in a small registry (:func:`register_architecture`); the STS-GCN
of :mod:`manicast.forecast.stsgcn` is registered as ``"stsgcn"``, the residual MLP of
:mod:`manicast.forecast.mlp` (the quick profile's) as ``"mlp"``.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import importlib
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from torch import nn

from manicast import __version__
from manicast.conventions import MODEL_RATE_HZ
from manicast.skeleton import FORECAST_JOINTS

CHECKPOINT_FORMAT = "manicast-forecaster"
CHECKPOINT_FORMAT_VERSION = 1

#: Input normalisations a checkpoint may declare. ``"none"``: the model sees local (waist-relative)
#: positions in metres as they come out of :mod:`manicast.data.windows`, and predicts the same.
NORMALISATIONS = ("none",)


@dataclass(frozen=True)
class Architecture:
    """A registered forecaster architecture.

    Attributes:
        name: registry name stored in checkpoints.
        config_cls: frozen dataclass of the architecture's hyper-parameters.
        model_cls: ``nn.Module`` built as ``model_cls(config)``, exposing ``model.config``.
    """

    name: str
    config_cls: type
    model_cls: type

    def config_from(self, fields: Mapping[str, Any]) -> Any:
        """The architecture's config from plain fields (a checkpoint's or a JSON file's).

        Raises:
            ValueError: naming the first unknown field, or the config's own complaint.
        """
        names = {f.name for f in dataclasses.fields(self.config_cls)}
        unknown = sorted(set(fields) - names)
        if unknown:
            raise ValueError(
                f"{self.config_cls.__name__}: unknown field {unknown[0]!r} (expected fields {sorted(names)})"
            )
        return self.config_cls(**_tuples(fields, self.config_cls))

    def build(self, config: Any = None) -> nn.Module:
        """A freshly initialised model: ``model_cls(config)``, the config's defaults when None."""
        return self.model_cls(self.config_cls() if config is None else config)


_REGISTRY: dict[str, Architecture] = {}
#: Architectures that live in modules imported on first use (keeps this module light).
_LAZY: dict[str, tuple[str, str, str]] = {
    "stsgcn": ("manicast.forecast.stsgcn", "STSGCNConfig", "STSGCN"),
    "mlp": ("manicast.forecast.mlp", "MLPConfig", "ResidualMLP"),
}


def register_architecture(name: str, config_cls: type, model_cls: type) -> None:
    """Make an architecture loadable from checkpoints under ``name``.

    Args:
        name: the name stored in checkpoints.
        config_cls: a dataclass; ``config_cls(**fields)`` must rebuild a config.
        model_cls: an ``nn.Module`` subclass built as ``model_cls(config)``.
    """
    if not dataclasses.is_dataclass(config_cls):
        raise ValueError(
            f"register_architecture({name!r}): config_cls must be a dataclass (got {config_cls})"
        )
    if not (isinstance(model_cls, type) and issubclass(model_cls, nn.Module)):
        raise ValueError(f"register_architecture({name!r}): model_cls must be an nn.Module (got {model_cls})")
    _REGISTRY[name] = Architecture(name, config_cls, model_cls)


def _resolve(name: str) -> Architecture | None:
    if name not in _REGISTRY and name in _LAZY:
        module_name, config_name, model_name = _LAZY[name]
        module = importlib.import_module(module_name)
        register_architecture(name, getattr(module, config_name), getattr(module, model_name))
    return _REGISTRY.get(name)


def architecture_names() -> list[str]:
    """Names of the registered architectures (built-in and added by :func:`register_architecture`)."""
    return sorted({*_REGISTRY, *_LAZY})


def get_architecture(name: str) -> Architecture:
    """A registered architecture by name.

    Raises:
        ValueError: for an unknown name (naming the known ones) or one whose module cannot be imported.
    """
    try:
        arch = _resolve(name)
    except ImportError as err:
        raise ValueError(f"architecture {name!r}: cannot import its module ({err})") from None
    if arch is None:
        raise ValueError(f"architecture: expected one of {architecture_names()}, found {name!r}")
    return arch


def architecture_for_config(config: Any) -> Architecture:
    """The registered architecture whose config class ``config`` is an instance of (exactly).

    Raises:
        ValueError: if no registered architecture uses ``type(config)``.
    """
    for name in architecture_names():
        try:
            arch = _resolve(name)
        except ImportError:
            continue
        if arch is not None and type(config) is arch.config_cls:
            return arch
    raise ValueError(
        f"{type(config).__name__} is not the config of a registered architecture "
        f"({architecture_names()}); call manicast.forecast.checkpoint.register_architecture first"
    )


def architecture_of(model: nn.Module) -> tuple[str, dict[str, Any]]:
    """Registry name and config fields of a model (unwraps DDP / ``torch.compile`` wrappers).

    Raises:
        ValueError: if the model's class is not registered or it has no dataclass ``config``.
    """
    model = unwrap_model(model)
    for name in (*_REGISTRY, *_LAZY):
        try:
            arch = _resolve(name)
        except ImportError:
            continue
        if arch is not None and type(model) is arch.model_cls:
            return name, config_fields(model)
    raise ValueError(
        f"model class {type(model).__qualname__} is not a registered forecaster architecture; "
        "call manicast.forecast.checkpoint.register_architecture first"
    )


def config_fields(model: nn.Module) -> dict[str, Any]:
    """The fields of a model's dataclass ``config`` (unwraps DDP / ``torch.compile`` wrappers).

    Raises:
        ValueError: if the model has no dataclass ``config``.
    """
    model = unwrap_model(model)
    config = getattr(model, "config", None)
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise ValueError(f"{type(model).__name__} has no dataclass .config to store in a checkpoint")
    return dataclasses.asdict(config)


@runtime_checkable
class NetworkShape(Protocol):
    """The window shape every forecaster network's ``config`` states (frames at the model rate)."""

    @property
    def joints(self) -> int:
        """Joints ``J`` per pose."""
        ...

    @property
    def history(self) -> int:
        """Observed frames ``T_hist``."""
        ...

    @property
    def horizon(self) -> int:
        """Forecast frames ``T_fut``."""
        ...


def network_shape(model: nn.Module) -> NetworkShape:
    """A network's ``config`` as its window shape (unwraps DDP / ``torch.compile`` wrappers).

    Raises:
        ValueError: if ``model.config`` lacks int ``joints``, ``history`` or ``horizon``.
    """
    config = getattr(unwrap_model(model), "config", None)
    names = ("joints", "history", "horizon")
    if not isinstance(config, NetworkShape) or not all(isinstance(getattr(config, n), int) for n in names):
        raise ValueError(
            f"{type(unwrap_model(model)).__name__}.config: expected int joints, history and horizon "
            f"(got {config!r})"
        )
    return config


def unwrap_model(model: nn.Module) -> nn.Module:
    """The bare module inside ``DistributedDataParallel`` or ``torch.compile`` wrappers."""
    while True:
        inner = getattr(model, "module", None) or getattr(model, "_orig_mod", None)
        if not isinstance(inner, nn.Module):
            return model
        model = inner


@dataclass(frozen=True)
class CheckpointMetadata:
    """What a checkpoint says about itself.

    Attributes:
        architecture: registry name (``"stsgcn"`` or ``"mlp"``).
        model_config: the architecture config's fields.
        joints: joint names of the ``J`` axis, in order.
        model_rate_hz: rate of the windows in Hz (25).
        history: observed frames ``T_hist`` (10).
        horizon: forecast frames ``T_fut`` (25).
        heading: window heading convention, ``"none"`` or ``"canonical"``.
        normalisation: input normalisation (see :data:`NORMALISATIONS`).
        recipe: training recipe (``"base"``, ``"manicast"``, ...), ``""`` when unknown.
        train_config: the resolved training config.
        data_path: the data directory (or a description of in-memory data).
        data_fingerprint: hex digest of the training and validation windows.
        tasks: tasks trained on (directory names), empty for a task-free corpus.
        seed: the training seed.
        epoch: the epoch (0-based) whose weights these are; -1 when not from training.
        val_loss_mm: validation loss of these weights in millimetres (NaN when unknown).
        package_version: ``manicast.__version__`` that wrote the file.
        torch_version: ``torch.__version__`` that wrote the file.
        created_utc: ISO-8601 time of writing.
        extra: anything else (JSON-like values).
    """

    architecture: str
    model_config: dict[str, Any]
    joints: tuple[str, ...] = FORECAST_JOINTS
    model_rate_hz: float = MODEL_RATE_HZ
    history: int = 10
    horizon: int = 25
    heading: str = "none"
    normalisation: str = "none"
    recipe: str = ""
    train_config: dict[str, Any] = field(default_factory=dict)
    data_path: str = ""
    data_fingerprint: str = ""
    tasks: tuple[str, ...] = ()
    seed: int = 0
    epoch: int = -1
    val_loss_mm: float = math.nan
    package_version: str = __version__
    torch_version: str = str(torch.__version__)
    created_utc: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "tasks", tuple(self.tasks))
        if self.normalisation not in NORMALISATIONS:
            raise ValueError(
                f"CheckpointMetadata.normalisation must be one of {NORMALISATIONS} "
                f"(got {self.normalisation!r})"
            )
        if self.heading not in ("none", "canonical"):
            raise ValueError(
                f"CheckpointMetadata.heading must be 'none' or 'canonical' (got {self.heading!r})"
            )
        for name in ("history", "horizon"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"CheckpointMetadata.{name} must be >= 1 (got {getattr(self, name)!r})")

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form stored in the file."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: str | Path | None = None) -> CheckpointMetadata:
        """Rebuild from :meth:`to_dict`; unknown keys (from newer writers) go to ``extra``."""
        names = {f.name for f in dataclasses.fields(cls)}
        missing = [n for n in ("architecture", "model_config") if n not in data]
        if missing:
            raise ValueError(f"{path}: metadata.{missing[0]}: missing from the checkpoint")
        known = {k: v for k, v in data.items() if k in names}
        unknown = {k: v for k, v in data.items() if k not in names}
        if unknown:
            known["extra"] = {**dict(known.get("extra", {})), **unknown}
        return cls(**known)


def _same(expected: Any, found: Any) -> bool:
    if isinstance(expected, float) or isinstance(found, float):
        try:
            return math.isclose(float(expected), float(found), rel_tol=1e-9, abs_tol=1e-12)
        except (TypeError, ValueError):
            return False
    if isinstance(expected, list | tuple) and isinstance(found, list | tuple):
        return len(expected) == len(found) and all(_same(e, f) for e, f in zip(expected, found, strict=True))
    if isinstance(expected, Mapping) and isinstance(found, Mapping):
        return set(expected) == set(found) and all(_same(expected[k], found[k]) for k in expected)
    return bool(expected == found)


def check_metadata(metadata: CheckpointMetadata, expected: Mapping[str, Any], path: str | Path) -> None:
    """Raise if a metadata field differs from what the caller needs.

    Args:
        metadata: what the checkpoint says.
        expected: field name -> required value, e.g. ``{"joints": FORECAST_JOINTS, "history": 10}``.
            ``model_config`` may be a partial mapping: only the given keys are compared.
        path: the checkpoint file, named in the error.

    Raises:
        ValueError: ``"<path>: <field>: checkpoint does not fit: expected <v>, found <v>"``.
    """
    names = {f.name for f in dataclasses.fields(CheckpointMetadata)}
    for key, want in expected.items():
        if key not in names:
            raise ValueError(f"{path}: {key}: not a checkpoint metadata field (known: {sorted(names)})")
        have = getattr(metadata, key)
        if key in ("model_config", "train_config", "extra") and isinstance(want, Mapping):
            for sub, sub_want in want.items():
                sub_have = have.get(sub, "<absent>")
                if not _same(sub_want, sub_have):
                    raise ValueError(
                        f"{path}: {key}.{sub}: checkpoint does not fit: "
                        f"expected {sub_want!r}, found {sub_have!r}"
                    )
            continue
        if not _same(want, have):
            raise ValueError(f"{path}: {key}: checkpoint does not fit: expected {want!r}, found {have!r}")


def save_checkpoint(
    path: str | Path, model: nn.Module, metadata: CheckpointMetadata | Mapping[str, Any]
) -> Path:
    """Write a self-describing checkpoint.

    Args:
        path: file to write (parent directories are created; written atomically via a temporary file).
        model: a registered forecaster (wrappers such as DDP are unwrapped).
        metadata: a :class:`CheckpointMetadata` or a mapping of its fields; ``architecture`` and
            ``model_config`` are filled from the model when absent and must agree with it when given;
            so are ``history`` and ``horizon`` (frames; the model's ``config``).

    Returns:
        The path written.
    """
    path = Path(path)
    arch_name, arch_config = architecture_of(model)
    fields = metadata.to_dict() if isinstance(metadata, CheckpointMetadata) else dict(metadata)
    fields.setdefault("architecture", arch_name)
    fields.setdefault("model_config", arch_config)
    if fields["architecture"] != arch_name or not _same(dict(fields["model_config"]), arch_config):
        raise ValueError(
            f"{path}: metadata describes architecture {fields['architecture']!r} {fields['model_config']!r} "
            f"but the model is {arch_name!r} {arch_config!r}"
        )
    shape = getattr(unwrap_model(model), "config", None)
    for name in ("history", "horizon"):  # the window the network takes: what inference must build
        frames = getattr(shape, name, None)
        if not isinstance(frames, int):
            continue
        fields.setdefault(name, frames)
        if int(fields[name]) != frames:
            raise ValueError(
                f"{path}: metadata.{name}: {fields[name]!r} frames, but the model's config takes "
                f"{frames!r} (inference builds its windows from the checkpoint's {name})"
            )
    if not fields.get("created_utc"):
        fields["created_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    meta = CheckpointMetadata(**_plain(fields))
    state = {k: v.detach().cpu() for k, v in unwrap_model(model).state_dict().items()}
    payload = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "metadata": _plain(meta.to_dict()),
        "state_dict": state,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def _plain(value: Any) -> Any:
    """Only built-in types, so that ``torch.load(weights_only=True)`` reads the file back."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return (
            type(value)(_plain(v) for v in value)
            if type(value) in (list, tuple)
            else list(map(_plain, value))
        )
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value)
    if isinstance(value, str | os.PathLike):
        return str(value) if isinstance(value, str) else os.fspath(value)
    raise ValueError(f"checkpoint metadata: {type(value).__name__} value {value!r} is not plain data")


def read_metadata(path: str | Path) -> CheckpointMetadata:
    """Only the metadata of a checkpoint (the weights are read but no model is built)."""
    return _read(Path(path))[0]


def _read(path: Path) -> tuple[CheckpointMetadata, dict[str, torch.Tensor]]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # unpickling errors come in many types
        raise ValueError(
            f"{path}: not a readable manicast checkpoint ({type(err).__name__}: {err})"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        from manicast.forecast.release import looks_like_release_state, raw_release_hint

        if looks_like_release_state(payload):
            raise ValueError(raw_release_hint(path))
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise ValueError(f"{path}: format: expected {CHECKPOINT_FORMAT!r}, found {found!r}")
    version = payload.get("format_version")
    if not isinstance(version, int) or version > CHECKPOINT_FORMAT_VERSION:
        raise ValueError(
            f"{path}: format_version: this manicast reads up to {CHECKPOINT_FORMAT_VERSION}, "
            f"found {version!r}"
        )
    for key, kind in (("metadata", "an object of metadata fields"), ("state_dict", "the weights")):
        if key not in payload:
            raise ValueError(f"{path}: {key}: missing from the checkpoint (it holds {kind} under {key!r})")
        if not isinstance(payload[key], dict):
            raise ValueError(f"{path}: {key}: expected a mapping, found {type(payload[key]).__name__}")
    return CheckpointMetadata.from_dict(payload["metadata"], path), payload["state_dict"]


def load_checkpoint(
    path: str | Path,
    expected: Mapping[str, Any] | None = None,
    map_location: str | torch.device = "cpu",
) -> tuple[nn.Module, CheckpointMetadata]:
    """Rebuild a forecaster from a checkpoint, checking that it fits.

    Args:
        path: the checkpoint file.
        expected: metadata fields the caller needs (see :func:`check_metadata`), e.g.
            :func:`expected_for_windows` of the data about to be forecast.
        map_location: device of the returned model.

    Returns:
        ``(model, metadata)``: the model in eval mode, on ``map_location``.

    Raises:
        FileNotFoundError: if the file does not exist.
        ValueError: naming the file, the field, the expected and the found value, when the file is not a
            manicast checkpoint, its architecture is unknown, its weights do not fit the architecture, or
            ``expected`` disagrees with it.
    """
    path = Path(path)
    meta, state = _read(path)
    if expected:
        check_metadata(meta, expected, path)
    try:
        arch = _resolve(meta.architecture)
    except ImportError as err:
        raise ValueError(f"{path}: architecture: cannot import {meta.architecture!r} ({err})") from None
    if arch is None:
        raise ValueError(
            f"{path}: architecture: expected one of {architecture_names()}, found {meta.architecture!r}"
        )
    config_fields = {f.name for f in dataclasses.fields(arch.config_cls)}
    unknown = sorted(set(meta.model_config) - config_fields)
    if unknown:
        raise ValueError(
            f"{path}: model_config.{unknown[0]}: not a field of {arch.config_cls.__name__} "
            f"(expected fields {sorted(config_fields)})"
        )
    try:
        config = arch.config_from(meta.model_config)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: model_config: does not build {arch.config_cls.__name__}: {err}") from None
    model = arch.build(config)
    _load_state(model, state, path)
    model.to(map_location)
    model.eval()
    return model, meta


def _tuples(fields: Mapping[str, Any], config_cls: type) -> dict[str, Any]:
    """Lists back to tuples for fields whose default is a tuple (frozen configs hash their fields)."""
    out = dict(fields)
    for f in dataclasses.fields(config_cls):
        default = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(default, tuple) and isinstance(out.get(f.name), list):
            out[f.name] = tuple(out[f.name])
    return out


def _load_state(model: nn.Module, state: Mapping[str, torch.Tensor], path: Path) -> None:
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    if missing:
        raise ValueError(f"{path}: state_dict.{missing[0]}: expected by the architecture, found absent")
    if extra:
        raise ValueError(f"{path}: state_dict.{extra[0]}: not a parameter of the architecture")
    for key, tensor in own.items():
        if tuple(state[key].shape) != tuple(tensor.shape):
            raise ValueError(
                f"{path}: state_dict.{key}: expected shape {tuple(tensor.shape)}, "
                f"found {tuple(state[key].shape)}"
            )
    model.load_state_dict(state)


def expected_for_windows(window_config: Any, include_heading: bool = False) -> dict[str, Any]:
    """Metadata a checkpoint must match to forecast windows made with ``window_config``.

    Args:
        window_config: a :class:`manicast.data.windows.WindowConfig`.
        include_heading: also require the same heading convention.

    Returns:
        Mapping for the ``expected`` argument of :func:`load_checkpoint`.
    """
    out: dict[str, Any] = {
        "joints": tuple(window_config.joints),
        "model_rate_hz": float(window_config.model_rate_hz),
        "history": int(window_config.history),
        "horizon": int(window_config.horizon),
    }
    if include_heading:
        out["heading"] = window_config.heading
    return out
