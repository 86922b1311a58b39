"""Loading model files that may be damaged or foreign: every failure one ``ModelError`` line.

``model_io.load_model`` raises ``ModelError`` for what it checks (missing files, bad format or
method); reading a truncated, random or empty weights file, a header without a field or
weights of another architecture raises safetensors', json's or torch's own errors. Callers
that face user-supplied files (the scoring node, ``scoop_evaluate``) load through
``load_one_model``, which turns each into a ``ModelError`` naming the file. No rclpy here.
"""

from __future__ import annotations

from safetensors import SafetensorError

from scoop_model.errors import ModelError
from scoop_model.model_io import LoadedModel, load_model, model_paths

# What reading a damaged or foreign model file raises besides ModelError: safetensors'
# parse errors, missing header keys, wrong types, size-mismatched tensors, unreadable files.
_LOAD_ERRORS = (SafetensorError, KeyError, TypeError, ValueError, RuntimeError, OSError)


def load_one_model(path: str, name: str | None = None) -> LoadedModel:
    """``model_io.load_model`` with every failure a one-line ``ModelError`` naming the file."""
    try:
        return load_model(path, name=name)
    except (ModelError, *_LOAD_ERRORS) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        if isinstance(exc, ModelError) and str(path) in reason:
            raise ModelError(reason) from exc
        if not isinstance(exc, ModelError):
            reason = f"{type(exc).__name__}: {reason}"
        header, weights = model_paths(path)
        raise ModelError(f"model {header} (weights {weights.name}): {reason}") from exc
