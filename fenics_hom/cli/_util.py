"""Helpers shared by subcommands."""
from __future__ import annotations

import contextlib
import json
import math
import os
import sys


@contextlib.contextmanager
def stdout_to_stderr(enabled: bool = True):
    """Send everything written to fd 1 (also by C libraries) to stderr, so that stdout carries
    only the JSON printed afterwards."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def finite(text: str) -> float:
    """argparse type: a finite number (nan and inf refused, exit 2: "invalid finite value")."""
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(text)
    return value


def print_json(obj) -> None:
    def clean(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        return x

    sys.stdout.write(json.dumps(clean(obj)) + "\n")
    sys.stdout.flush()


@contextlib.contextmanager
def input_errors(path, *more: type[BaseException], what: str = ""):
    """Inside: reading the input `path`.  A missing or malformed file (OSError, ValueError,
    KeyError, and the `more` a reader raises) becomes a ConfigError (exit 2) naming the file
    once, with `what` it is not."""
    from ..config import ConfigError

    caught: tuple[type[BaseException], ...] = (OSError, ValueError, KeyError, *more)
    try:
        yield
    except caught as exc:
        msg = str(exc)
        if what:
            msg = f"{what} ({msg})"
        raise ConfigError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None


def load_model_checked(model_dir):
    """A trained model directory, or ConfigError (exit 2) naming it and what is wrong: not a
    model directory, an unreadable model.json or weights that do not fit its architecture."""
    import pickle

    from ..nn.train import load_model

    # RuntimeError: torch's load_state_dict on weights of another architecture;
    # UnpicklingError: a model.pt that is not torch's
    with input_errors(model_dir, RuntimeError, pickle.UnpicklingError):
        return load_model(model_dir)


def load_bending_checked(path, moment_key: str = "auto"):
    """A bending sweep, or ConfigError (exit 2) naming the file: missing, not HDF5, another
    kind of sweep, or without the moments asked for."""
    from ..nn.data import load_bending

    with input_errors(path):
        return load_bending(path, moment_key)
