"""The cache of finished compression cases (DIR/cases/KEY.json): what a case's numbers depend
on, hashed, so a rerun reuses a case only when nothing it depends on has changed."""
from __future__ import annotations

import functools
from pathlib import Path

# the modules whose code decides a compression case's numbers (meshes, forms, the sheets,
# the solver, the networks' evaluation, the curvature fit, the step files the surface
# distances are read from)
CODE = ("fenics_hom.forms", "fenics_hom.meshes", "fenics_hom.macro.problem",
        "fenics_hom.macro.native", "fenics_hom.macro.scene", "fenics_hom.macro.output",
        "fenics_hom.macro.energy", "fenics_hom.macro.sheet", "fenics_hom.solve",
        "fenics_hom.meshing", "fenics_hom.config", "fenics_hom.contact", "fenics_hom.nn.model",
        "fenics_hom.nn.taylor", "fenics_hom.nn.train", "fenics_hom.nn.coupling",
        "fenics_hom.nn.invariants", "fenics_hom.experiments.compression")


# the modules only a network's sheet runs (loading and evaluating the networks, the relaxed
# strain map): a native sample's or a closed form's numbers do not depend on them, so a
# change to the trainer leaves those cases (hours of native runs) valid
NETWORK_CODE = ("fenics_hom.nn.model", "fenics_hom.nn.taylor", "fenics_hom.nn.train",
                "fenics_hom.nn.coupling", "fenics_hom.nn.invariants")

# the homogenized sheet's own modules: a native sample (macro/native.py on macro/problem.py)
# never runs them, so a change to the sheet leaves the native cases valid
SHEET_CODE = ("fenics_hom.macro.energy", "fenics_hom.macro.sheet")

# what a case runs: a native sample, a sheet without networks (a laminate's closed form), a
# sheet with networks
KINDS = ("native", "sheet", "network")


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
    return {**stamp, "code_sha256": code_hash(case_kind(stamp))}


def case_kind(stamp: dict) -> str:
    """Which of KINDS a stamped case is: the code it runs."""
    from .compression import split_model

    if stamp["model"] == "native-tets" or split_model(stamp["model"])[0] == "native":
        return "native"
    networks = stamp["model_sha256"] is not None or stamp["membrane_sha256"] is not None
    return "network" if networks else "sheet"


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


def code_units(kind: str = "network") -> list[Path]:
    """Where the modules of CODE that a case of this kind runs live (a sheet without networks
    leaves NETWORK_CODE out, a native sample SHEET_CODE too): a package's directory
    (code_hash reads all its .py files) or a module's file."""
    import importlib

    if kind not in KINDS:
        raise ValueError(f"kind {kind!r}: one of {KINDS}")
    skip = {"network": (), "sheet": NETWORK_CODE, "native": NETWORK_CODE + SHEET_CODE}[kind]
    units = []
    for name in CODE:
        if name in skip:
            continue
        path = Path(str(importlib.import_module(name).__file__))
        units.append(path.parent if path.name == "__init__.py" else path)
    return units


def _digest(units, listing, read) -> str:
    """sha256 over the units' sources: a directory's .py files by name, each name and its
    bytes (`listing(dir)` names a directory's files, `read(path)` gives one's bytes)."""
    import hashlib

    h = hashlib.sha256()
    for unit in units:
        names = sorted(n for n in listing(unit) if n.endswith(".py")) if unit.suffix != ".py" \
            else [unit.name]
        for n in names:
            h.update(n.encode())
            h.update(read(unit / n if unit.suffix != ".py" else unit))
    return h.hexdigest()


def code_hash(kind: str = "network") -> str:
    """sha256 over the sources of CODE that a case of this kind runs (code_units), so a
    cached case is not reused across changes to code it depends on."""
    return _digest(code_units(kind), lambda d: [f.name for f in d.glob("*.py")],
                   lambda f: f.read_bytes())


def _git(root: Path, *args) -> bytes:
    import subprocess

    return subprocess.run(["git", "-C", str(root), *args], check=True,
                          capture_output=True).stdout


def code_hash_at(commit: str, repo: Path, kind: str = "network") -> str | None:
    """code_hash of the same modules as they were at a git commit of the checkout `repo`
    (None if one of them did not exist then)."""
    import subprocess

    root = Path(repo).resolve()

    def listing(d: Path) -> list[str]:
        return _git(root, "ls-tree", "--name-only",
                    f"{commit}:{rel_to(d, root)}").decode().split()

    try:
        return _digest(code_units(kind), listing,
                       lambda f: _git(root, "show", f"{commit}:{rel_to(f, root)}"))
    except subprocess.CalledProcessError:
        return None


def revalidate(case_file, stamp: dict, repo: Path, depth: int = 400) -> str | None:
    """A cached case whose stamp differs from `stamp` (the current one) in the code's hash
    only, checked against git history: the commit whose sources hash to the case's recorded
    code hash (searched among the commits that touched CODE, from the last commit that wrote
    the case file back, at most `depth`) identifies the code that computed it; when the
    sources the case depends on (code_units for its kind) are the same at that commit as
    now, the case is still valid.  Returns that commit, or None (then it is stale).  A case
    stamped under another kind's hash (a native case before native cases left NETWORK_CODE,
    then SHEET_CODE out) is matched with any kind's hash at the commit."""
    import json

    old = json.loads(Path(case_file).read_text()).get("stamp", {})
    if {k: v for k, v in old.items() if k != "code_sha256"} != \
            {k: v for k, v in stamp.items() if k != "code_sha256"}:
        return None
    root = Path(repo).resolve()
    kind = case_kind(stamp)
    written = _git(root, "log", "-1", "--format=%H", "--",
                   rel_to(case_file, root)).decode().strip()
    if not written:
        return None
    paths = [rel_to(u, root) for u in code_units("network")]
    for commit in _git(root, "log", f"-{depth}", "--format=%H", written, "--",
                       *paths).decode().split():
        then = {k: code_hash_at(commit, root, k) for k in KINDS}
        if old.get("code_sha256") in then.values():
            return commit if then[kind] == stamp["code_sha256"] else None
    return None


@functools.lru_cache(maxsize=None)
def rel_to(path, root: Path) -> str:
    """`path` relative to the checkout `root`, also when the checkout is mounted at two places
    (docker/run: /src and its own path), through the top level of the path's own checkout
    (cached: revalidation asks for the same sources at every commit it reads)."""
    path = Path(path).resolve()
    try:
        return path.relative_to(root).as_posix()
    except ValueError:
        here = path if path.is_dir() else path.parent
        top = _git(here, "rev-parse", "--show-toplevel").decode().strip()
        return path.relative_to(Path(top).resolve()).as_posix()


def _model_hash(model):
    """The weights' hash of a model directory (None for closed-form and native entries)."""
    from ..nn.data import file_hash

    f = Path(str(model)) / "model.pt" if model else None
    return file_hash(f) if f is not None and f.exists() else None


def scenes_by_name(scenes_dir) -> dict[str, Path]:
    """{[scene] name: scene file} of the scene files in a directory (an output directory
    docs/<name>[-nN] was written from the scene of that name: scene_name)."""
    from ..macro.scene import read_toml

    out = {}
    for s in sorted(Path(scenes_dir).glob("*.toml")):
        name = read_toml(s).get("scene", {}).get("name")
        if name:
            out[name] = s
    return out


def scene_name(out_dir) -> str:
    """The scene an output directory docs/<name>[-nN] holds a run of: its name without the
    rank-count suffix of a run on N ranks (compression-structured-n2: compression-structured)."""
    import re

    return re.sub(r"-n\d+$", "", Path(out_dir).name)


def current_stamp(case: dict, scene_path) -> dict:
    """The stamp a cached case (its JSON, read) would get from this scene and code now."""
    from ..macro.scene import read_toml

    old = case.get("stamp", {})
    membrane = read_toml(scene_path).get("material", {}).get("membrane_model")
    return case_stamp(scene_path, old.get("model", ""), membrane, old.get("width"))


def stale_cases(out_dir, scene_path) -> list[Path]:
    """The cached cases under out_dir/cases whose stamp is not what this scene and the
    current code give (their rows were computed by other code or settings)."""
    import json

    stale = []
    for f in sorted((Path(out_dir) / "cases").glob("*.json")):
        case = json.loads(f.read_text())
        if case.get("stamp") != current_stamp(case, scene_path):
            stale.append(f)
    return stale
