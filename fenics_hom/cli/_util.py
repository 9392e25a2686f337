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
