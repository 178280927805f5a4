"""Saved models: a directory with `weights.pt` (a state_dict) and `config.json`.

    MODEL/
      weights.pt     torch.save(model.state_dict()); read back with torch.load(weights_only=True),
                     so loading never unpickles arbitrary objects
      config.json    format, architecture, label map, data config (signal, window, step, split, SNR,
                     ...), normalisation, training config, dataset checksum, project and torch versions,
                     metrics and history of the run, and `weights_sha256` (the sha256 of weights.pt)

Both files are written atomically (temporary file, fsync, rename: `cosim.dataset.atomic_write_bytes`),
weights first, config last, so a model directory holds either the previous complete model or the new
one; `save_model(new=True)` (`gear-classify train`) writes them into a temporary folder renamed into
place, never over a folder that holds something. `load_model` verifies weights.pt against `weights_sha256` and refuses a config that misses a key
or a weights file that is not this network's, with one clear line naming the file.

`check_compatible` refuses data of another window length or with classes the model does not know.
"""

from __future__ import annotations

import hashlib
import io
import json
import platform
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

import torch

from classifier.data import DataConfig, Normaliser
from classifier.model import Table4CNN, Table4Config

FORMAT = "gearte-classifier"
FORMAT_VERSION = 1
WEIGHTS = "weights.pt"
CONFIG = "config.json"


def project_version() -> str:
    try:
        from importlib.metadata import version

        return version("gearte")
    except Exception:  # not installed: the source tree's own version
        try:
            from gearte_physics import __version__

            return str(__version__)
        except Exception:
            return "unknown"


@dataclass
class SavedModel:
    """A model loaded from disk with what it needs to be applied to new data."""

    model: Table4CNN
    classes: list[str]
    data_config: DataConfig
    normaliser: Normaliser
    config: dict
    path: Path

    @property
    def window(self) -> int:
        return self.model.config.input_length


def save_model(path: str | Path, model: Table4CNN, classes: Sequence[str], data_config: DataConfig,
               normaliser: Normaliser, train_config: dict, dataset_sha256: str,
               dataset_path: str | None = None, metrics: dict | None = None,
               history: dict | None = None, new: bool = False, option: str = "path") -> Path:
    """Write MODEL/weights.pt and MODEL/config.json; returns the directory.

    With `new`, MODEL must still be absent or empty when the model is saved (a result is never written
    over another, also when another process filled the folder during training): both files are written
    into a temporary folder beside it and renamed into place at once, else a ValueError naming `option`
    (the CLI's ``--out``) and nothing is written (`cosim.dataset.write_new_folder`)."""
    out = Path(path)
    if len(classes) != model.config.n_classes:
        raise ValueError(f"classes must have {model.config.n_classes} entries, got {list(classes)}")
    from cosim.dataset import atomic_write_bytes, write_new_folder

    buf = io.BytesIO()
    torch.save(model.state_dict(), buf)
    weights = buf.getvalue()
    config = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "architecture": model.config.to_dict(),
        "label_map": {c: i for i, c in enumerate(classes)},
        "data": data_config.to_dict(),
        "normalisation": normaliser.to_dict(),
        "training": train_config,
        "dataset": {"sha256": dataset_sha256, "path": None if dataset_path is None else str(dataset_path)},
        "project_version": project_version(),
        "torch_version": torch.__version__,
        "python_version": platform.python_version(),
        "created_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "metrics": metrics,
        "history": history,
        "weights_sha256": hashlib.sha256(weights).hexdigest(),
    }
    config_bytes = (json.dumps(config, indent=2, default=float) + "\n").encode()
    if new:
        return write_new_folder(out, {WEIGHTS: weights, CONFIG: config_bytes}, option)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / WEIGHTS, weights)
    atomic_write_bytes(out / CONFIG, config_bytes)
    return out


#: config.json keys `load_model` needs
REQUIRED_KEYS = ("format", "format_version", "architecture", "label_map", "data", "normalisation",
                 "weights_sha256")


def load_model(path: str | Path) -> SavedModel:
    """Read a model directory written by `save_model` (weights loaded with weights_only=True)."""
    d = Path(path)
    cpath, wpath = d / CONFIG, d / WEIGHTS
    if not cpath.is_file() or not wpath.is_file():
        raise ValueError(f"model must be a directory with {CONFIG} and {WEIGHTS}, got {str(d)!r}")
    try:
        config = json.loads(cpath.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{cpath} is not valid JSON ({exc})") from None
    if not isinstance(config, dict):
        raise ValueError(f"{cpath} must hold a JSON object, got {type(config).__name__}")
    if config.get("format") != FORMAT or config.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{cpath} is not a {FORMAT} v{FORMAT_VERSION} model config "
                         f"(format {config.get('format')!r} v{config.get('format_version')!r})")
    missing = [k for k in REQUIRED_KEYS if k not in config]
    if missing:
        raise ValueError(f"{cpath} misses the key(s) {', '.join(missing)} (not a complete saved model)")
    actual = hashlib.sha256(wpath.read_bytes()).hexdigest()
    if actual != config["weights_sha256"]:
        raise ValueError(f"{wpath} does not match its config's weights_sha256 (sha256 {actual[:12]}..., "
                         f"recorded {str(config['weights_sha256'])[:12]}...): the file changed after it was saved")
    try:
        arch = Table4Config.from_dict(config["architecture"])
        label_map = config["label_map"]
        classes = sorted(label_map, key=label_map.get)
        data_config = DataConfig.from_dict(config["data"])
        normaliser = Normaliser.from_dict(config["normalisation"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{cpath} has an invalid entry ({type(exc).__name__}: {exc})") from None
    if len(classes) != arch.n_classes:
        raise ValueError(f"{cpath}: label_map has {len(classes)} classes, the network {arch.n_classes}")
    model = Table4CNN(arch)
    try:
        state = torch.load(wpath, map_location="cpu", weights_only=True)
        model.load_state_dict(state)
    except Exception as exc:  # not a state_dict of this network (pickle error, wrong keys or shapes)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"{wpath} is not a saved Table 4 network ({type(exc).__name__}: {first[:200]})") from None
    model.eval()
    return SavedModel(model=model, classes=classes, data_config=data_config,
                      normaliser=normaliser, config=config, path=d)


def check_compatible(saved: SavedModel, window: int | None = None,
                     classes: Sequence[str] | None = None) -> None:
    """Clear error when data has another window length, or classes the model was not trained on."""
    if window is not None and int(window) != saved.window:
        raise ValueError(f"window length must be {saved.window} samples for model {saved.path} "
                         f"(trained on {saved.window}), got {window}")
    if classes is not None:
        unknown = [c for c in classes if c not in saved.classes]
        if unknown:
            raise ValueError(f"label set mismatch: data has class(es) {', '.join(map(repr, unknown))} that "
                             f"model {saved.path} was not trained on (it knows {', '.join(saved.classes)})")
