"""Shared by the benchmarks that build a compression scene's cases: the [models] entries they
will run, checked before any solve (`compression.load` checks only the scene's cell files,
since the command line may replace a network entry)."""
from __future__ import annotations


def refuse_missing_models(parser, scene_path, models: dict, labels, option: str = "") -> None:
    """Exit 2 through `parser.error` when one of `labels` is not a [models] entry of the scene
    or names a missing network directory or cell file.  option: the command-line option the
    labels came from, named in the message."""
    from fenics_hom.config import ConfigError
    from fenics_hom.experiments.compression import check_models

    labels = list(labels)
    unknown = sorted(set(labels) - set(models))
    if unknown:
        parser.error(f"{option + ' ' if option else ''}{' '.join(unknown)}: not a [models] "
                     f"label of {scene_path}")
    try:
        check_models({m: models[m] for m in labels}, f"{scene_path}: [models]")
    except ConfigError as e:
        parser.error(str(e))
