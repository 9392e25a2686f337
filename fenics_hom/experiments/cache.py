"""The cache of finished compression cases (DIR/cases/KEY.json): what a case's numbers depend
on, hashed, so a rerun reuses a case only when nothing it depends on has changed."""
from __future__ import annotations

from pathlib import Path

# the modules whose code decides a compression case's numbers (meshes, forms, the sheets,
# the solver, the networks' evaluation, the curvature fit)
CODE = ("fenics_hom.forms", "fenics_hom.meshes", "fenics_hom.macro", "fenics_hom.solve",
        "fenics_hom.meshing", "fenics_hom.config", "fenics_hom.contact", "fenics_hom.nn.model",
        "fenics_hom.nn.taylor", "fenics_hom.nn.train", "fenics_hom.experiments.compression")


# the modules only a network's sheet runs (loading and evaluating the networks): a native
# sample's or a closed form's numbers do not depend on them, so a change to the trainer
# leaves those cases (hours of native runs) valid
NETWORK_CODE = ("fenics_hom.nn.model", "fenics_hom.nn.taylor", "fenics_hom.nn.train")


# tables that list cases, each case stamped with its own entry instead
PER_CASE_TABLES = ("models", "widths", "sizes")


def case_stamp(scene_path, model: str, membrane_model, width: float) -> dict:
    """What a cached case's numbers depend on: the scene's settings (all but [models]), the
    model (its weights, or the native or laminate cell file's content), the membrane network,
    the width and the code."""
    from ..nn.data import file_hash
    from .compression import CELL_MODELS, split_model

    # a native sample or a laminate's closed form: no membrane network; a cell file's content
    prefix, target = split_model(model)
    cell = target if prefix in CELL_MODELS else None
    stamp = {"scene_sha256": scene_hash(scene_path), "model": model,
             "model_sha256": _model_hash(target), "width": width,
             "membrane_sha256": None if cell or model == "native-tets"
             else _model_hash(membrane_model),
             "native_cell_sha256": file_hash(cell) if cell else None}
    networks = stamp["model_sha256"] is not None or stamp["membrane_sha256"] is not None
    return {**stamp, "code_sha256": code_hash(networks)}


def scene_hash(scene_path) -> str:
    """sha256 of the scene's tables without [models], [widths] and [sizes]: another model,
    width or patch size (or a comment) does not make the cases already run stale, any other
    setting does.  A case's own width or size is in its stamp (case_stamp's `width`: a strip's
    width, a square patch's side, whose compression follows from it and the scene's [load])."""
    import hashlib
    import json

    from ..macro.scene import read_toml

    d = {k: v for k, v in read_toml(scene_path).items() if k not in PER_CASE_TABLES}
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


def code_hash(networks: bool = True) -> str:
    """sha256 over the sources of CODE (a package: all its .py files), so a cached case is
    not reused across code changes; without NETWORK_CODE for a case that runs no network."""
    import hashlib
    import importlib

    h = hashlib.sha256()
    for name in CODE:
        if not networks and name in NETWORK_CODE:
            continue
        mod = importlib.import_module(name)
        path = Path(str(mod.__file__))
        files = sorted(path.parent.glob("*.py")) if path.name == "__init__.py" else [path]
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _model_hash(model):
    """The weights' hash of a model directory (None for closed-form and native entries)."""
    from ..nn.data import file_hash

    f = Path(str(model)) / "model.pt" if model else None
    return file_hash(f) if f is not None and f.exists() else None
