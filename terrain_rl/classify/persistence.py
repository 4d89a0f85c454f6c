"""Saving and loading classifiers as versioned parameters (``.npz`` or ``.json``), never pickle.

The file holds the estimator's constructor parameters, its class labels and feature set, the
standardisation, the class priors and every mixture's weights, means, covariances and precision Cholesky
factors: everything prediction reads, so a loaded model predicts bit-for-bit what the saved one did.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from sklearn.mixture import GaussianMixture

from .._atomic import save_npz_atomic, write_text_atomic
from .._npz import load_npz
from ..errors import FileFormatError, InputError
from ..features.cells import CELL_FEATURES
from .gmm import SaliencyGMMClassifier
from .threshold import ThresholdClassifier

MODEL_FORMAT = "terrain_rl.classifier"
MODEL_VERSION = 1

_MIXTURE_ARRAYS = ("weights_", "means_", "covariances_", "precisions_cholesky_", "precisions_")


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def _model_record(model) -> tuple[dict, dict]:
    """(JSON header, arrays) describing a fitted model."""
    if isinstance(model, ThresholdClassifier):
        return {"estimator": "ThresholdClassifier", "params": _plain(model.get_params())}, {}
    if not isinstance(model, SaliencyGMMClassifier):
        raise InputError(f"only SaliencyGMMClassifier and ThresholdClassifier can be saved, got "
                         f"{type(model).__name__}")
    if not hasattr(model, "mixtures_"):
        raise InputError("the classifier is not fitted: fit it before saving")
    params = model.get_params()
    if params.get("random_state") is not None and not isinstance(params["random_state"], (int, np.integer)):
        params["random_state"] = None  # a RandomState object has no stable text form; it only affects fitting
    header = {
        "estimator": "SaliencyGMMClassifier",
        "params": _plain(params),
        "classes": _plain(model.classes_.tolist()),
        "classes_dtype": model.classes_.dtype.str if model.classes_.dtype.kind != "O" else "O",
        "feature_set": None if model.feature_set_ is None else list(model.feature_set_),
        "n_features_in": int(model.n_features_in_),
        "n_components": [int(k) for k in model.n_components_],
        "threshold": model.threshold_,
        "n_dropped_nan": int(model.n_dropped_nan_),
        "n_iter": int(model.n_iter_),
        "mixtures": [{"n_components": int(m.n_components), "covariance_type": m.covariance_type,
                      "converged": bool(m.converged_), "n_iter": int(m.n_iter_),
                      "lower_bound": float(m.lower_bound_)} for m in model.mixtures_],
    }
    arrays = {"mean_": model.mean_, "scale_": model.scale_, "class_log_prior_": model.class_log_prior_}
    for i, mixture in enumerate(model.mixtures_):
        for name in _MIXTURE_ARRAYS:
            arrays[f"mixture{i}:{name}"] = getattr(mixture, name)
    return header, arrays


#: The folder of the models that ship with the package.
MODELS_DIR = Path(__file__).parent / "models"


def shipped_models() -> tuple[str, ...]:
    """The names :func:`load_model` takes for the models that ship with the package."""
    return tuple(sorted(p.stem for p in MODELS_DIR.glob("*.npz")))


def save_model(model, path) -> None:
    """Write a fitted classifier to ``path``: ``.npz`` (arrays + JSON header) or ``.json`` (all text; the
    saliency GMM and the threshold rule). A boosted model writes its own ``.npz`` (its trees as arrays)."""
    from .boosted import BoostedTerrainClassifier
    from .contextual import ContextualPointClassifier

    path = Path(path)
    if isinstance(model, (BoostedTerrainClassifier, ContextualPointClassifier)):
        if path.suffix.lower() != ".npz":
            raise InputError(f"{path}: a boosted model is saved as .npz, got {path.suffix or 'no extension'}")
        model.save(path)
        return
    header, arrays = _model_record(model)
    header = {"format": MODEL_FORMAT, "version": MODEL_VERSION, **header}
    if path.suffix.lower() == ".json":
        header["arrays"] = {k: {"shape": list(v.shape), "data": np.asarray(v).ravel().tolist()}
                            for k, v in arrays.items()}
        write_text_atomic(path, json.dumps(header, indent=1))
    elif path.suffix.lower() == ".npz":
        save_npz_atomic(path, {"__header__": np.array(json.dumps(header)), **arrays})
    else:
        raise InputError(f"{path}: a model is saved as .npz or .json, got {path.suffix or 'no extension'}")


def _read(path: Path) -> tuple[dict, dict]:
    if not path.is_file():
        raise FileFormatError(f"{path}: no such file")
    try:
        if path.suffix.lower() == ".json":
            header = json.loads(path.read_text())
            arrays = {k: np.asarray(v["data"], dtype=np.float64).reshape(v["shape"])
                      for k, v in header.pop("arrays", {}).items()}
        else:
            with load_npz(path) as data:
                if "__header__" not in data.files:
                    raise FileFormatError(f"{path}: not a terrain_rl model (no header)")
                header = json.loads(str(data["__header__"]))
                arrays = {k: data[k] for k in data.files if k != "__header__"}
    except FileFormatError:
        raise
    except (OSError, ValueError, KeyError, TypeError, EOFError) as exc:
        raise FileFormatError(f"{path}: corrupt or unreadable model ({type(exc).__name__}: {exc})") from exc
    if not isinstance(header, dict) or header.get("format") != MODEL_FORMAT:
        raise FileFormatError(f"{path}: not a terrain_rl classifier (expected a file written by save_model)")
    if int(header.get("version", 0)) > MODEL_VERSION:
        raise FileFormatError(f"{path}: model format version {header['version']} is newer than this terrain_rl "
                              f"reads ({MODEL_VERSION}); upgrade terrain_rl")
    return header, arrays


def load_model(path):
    """Read a classifier written by :func:`save_model`, or a shipped one by name (:func:`shipped_models`:
    ``oakland-3class``, ``oakland-5class``, ``saliency_cells``); wrong or corrupt files raise
    ``FileFormatError``."""
    from .boosted import BOOSTED_FORMAT, BoostedTerrainClassifier
    from .contextual import CONTEXTUAL_FORMAT, ContextualPointClassifier

    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"load_model takes a shipped model's name ({', '.join(shipped_models())}) or a path to a "
                         f"saved model, got {type(path).__name__}")
    if isinstance(path, str) and path in shipped_models():
        path = MODELS_DIR / f"{path}.npz"
    path = Path(path)
    if not path.is_file():
        hint = "" if path.suffix else f"; the shipped models are {', '.join(shipped_models())}"
        raise FileFormatError(f"{path}: no such file{hint}")
    if path.suffix.lower() == ".npz":
        try:
            with load_npz(path) as data:
                kind = str(data["__format__"]) if "__format__" in data.files else None
        except (OSError, ValueError, EOFError) as exc:
            raise FileFormatError(f"{path}: corrupt or unreadable model ({type(exc).__name__}: {exc})") from exc
        if kind == BOOSTED_FORMAT:
            return BoostedTerrainClassifier.load(path)
        if kind == CONTEXTUAL_FORMAT:
            return ContextualPointClassifier.load(path)
    header, arrays = _read(path)
    try:
        if header["estimator"] == "ThresholdClassifier":
            return ThresholdClassifier(**header["params"]).fit(np.empty((0, len(CELL_FEATURES))))
        model = SaliencyGMMClassifier(**header["params"])
        dtype = object if header["classes_dtype"] == "O" else np.dtype(header["classes_dtype"])
        model.classes_ = np.array(header["classes"], dtype=dtype)
        model.feature_set_ = None if header["feature_set"] is None else tuple(header["feature_set"])
        model.n_features_in_ = int(header["n_features_in"])
        model.n_components_ = list(header["n_components"])
        model.threshold_ = header["threshold"]
        model.n_dropped_nan_ = int(header["n_dropped_nan"])
        model.n_iter_ = int(header["n_iter"])
        model.mean_ = arrays["mean_"]
        model.scale_ = arrays["scale_"]
        model.class_log_prior_ = arrays["class_log_prior_"]
        model.mixtures_ = []
        for i, info in enumerate(header["mixtures"]):
            mixture = GaussianMixture(n_components=info["n_components"], covariance_type=info["covariance_type"],
                                      reg_covar=model.reg_covar)
            for name in _MIXTURE_ARRAYS:
                setattr(mixture, name, arrays[f"mixture{i}:{name}"])
            mixture.converged_ = info["converged"]
            mixture.n_iter_ = info["n_iter"]
            mixture.lower_bound_ = info["lower_bound"]
            mixture.n_features_in_ = model.n_features_in_
            model.mixtures_.append(mixture)
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: inconsistent model file ({type(exc).__name__}: {exc})") from exc
    return model
