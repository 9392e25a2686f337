"""Macro scale: scenes (TOML) and the homogenized thin-sheet simulator."""
