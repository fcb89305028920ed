"""Presets: robots and surfaces as TOML files in ``hil_sim/presets/``.

A preset file has ``kind`` ("robot" or "surface"), a one-line ``summary`` and a
``[params]`` table whose keys are fields of ``sim_params_t`` (hil_sim/csrc/sim_api.h);
arrays are per mechanism ``[rear, front]`` or per material. Every number carries a
comment saying where it comes from. Fields a preset does not set keep
``sim_default_params()`` (their sources are noted in hil_sim/csrc/plant.c).

``resolve()`` layers: library defaults < robot preset < surface preset < voltage <
explicit overrides (sim_params_t fields) < registry values (``--set NAME=VALUE``,
``--spread``; names and ranges in ``hil_sim/params.py``).

A robot or surface may also be a preset FILE: anything that ends in ``.toml`` or
names a path (``--preset fitted.toml``, ``--preset runs/fit/i-shape.toml``), e.g.
the preset ``manduca sim fit`` writes.
"""

from __future__ import annotations

import ctypes as C
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from host.errors import UsageError

from .capi import SimParams

PRESET_DIR = Path(__file__).resolve().parent / "presets"
DEFAULT_ROBOT = "midline-s"
DEFAULT_SURFACE = "table"
DEFAULT_VOLTAGE = 11.0  # V, the paper's actuation voltage (Experiments)
VOLTAGE_RANGE = (0.5, 30.0)  # sim_set_supply accepts 0 < v <= 30


@dataclass
class Preset:
    name: str
    kind: str
    summary: str
    params: dict[str, Any]
    path: Path
    # a robot preset's values for one surface (e.g. a fitted mu), applied over that
    # surface preset: [surface_params.table] in the file
    surface_params: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass
class Resolved:
    """What an emulator runs: the names and the sim_params_t overrides, in layer order."""

    robot: str
    surface: str
    voltage: float
    params: dict[str, Any] = field(default_factory=dict)
    sets: dict[str, float] = field(default_factory=dict)  # registry name -> value (--set)


def is_path(name: str) -> bool:
    """A preset given as a file (``fitted.toml``, ``./x``, ``runs/fit/a.toml``)."""
    return name.endswith(".toml") or "/" in name or os.sep in name


def label(name: str) -> str:
    """A preset's short name: a file's stem, else the name itself."""
    return Path(name).stem if is_path(name) else name


def _load_file(path: Path) -> Preset:
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise UsageError(f"preset file {path} does not parse: {e}",
                         "fix the TOML syntax (see the other presets)") from e
    kind = data.get("kind")
    if kind not in ("robot", "surface"):
        raise UsageError(f"preset {path.name} has kind {kind!r}",
                         'use kind = "robot" or "surface"')
    params = data.get("params", {})
    if not isinstance(params, dict):
        raise UsageError(f"preset {path.name}: [params] is not a table", "see the other presets")
    check_params(params, path.name)
    per_surface = data.get("surface_params", {})
    if not isinstance(per_surface, dict) or not all(isinstance(v, dict)
                                                    for v in per_surface.values()):
        raise UsageError(f"preset {path.name}: [surface_params.NAME] must be tables",
                         "e.g. [surface_params.table] with mu = [...]")
    for name, values in per_surface.items():
        check_params(values, f"{path.name} [surface_params.{name}]")
    return Preset(path.stem, kind, str(data.get("summary", "")), params, path, per_surface)


def all_presets() -> list[Preset]:
    return [_load_file(p) for p in sorted(PRESET_DIR.glob("*.toml"))]


def names(kind: str) -> list[str]:
    return [p.name for p in all_presets() if p.kind == kind]


def load(name: str, kind: str) -> Preset:
    """The preset called ``name`` (or the preset file ``name``) of the given kind, or a
    UsageError listing the valid ones."""
    if is_path(name):
        file = Path(name)
        if not file.is_file():
            raise UsageError(f"unknown {kind} preset '{name}': the file does not exist",
                             f"give a {kind} preset TOML file or one of: "
                             f"{', '.join(names(kind))}")
        preset = _load_file(file)
        if preset.kind != kind:
            raise UsageError(f"preset file {name} is a {preset.kind} preset, not a {kind}",
                             f'a {kind} preset file has kind = "{kind}"')
        return preset
    path = PRESET_DIR / f"{name}.toml"
    valid = ", ".join(names(kind))
    if not path.exists():
        raise UsageError(f"unknown {kind} preset '{name}'",
                         f"choose one of: {valid} (`manduca sim presets` lists them)")
    preset = _load_file(path)
    if preset.kind != kind:
        raise UsageError(f"'{name}' is a {preset.kind} preset, not a {kind}",
                         f"choose one of: {valid}")
    return preset


def check_voltage(volts: float) -> float:
    lo, hi = VOLTAGE_RANGE
    if not lo <= volts <= hi:
        raise UsageError(f"supply voltage {volts:g} V is out of range",
                         f"use {lo:g}..{hi:g} V (the paper used 10-14 V, 11 V by default)")
    return float(volts)


def resolve(robot: str = DEFAULT_ROBOT, surface: str = DEFAULT_SURFACE,
            voltage: float | None = None, overrides: dict[str, Any] | None = None,
            sets: dict[str, float] | None = None) -> Resolved:
    """The layers (see the module doc); ``sets`` are registry names, range-checked."""
    rp = load(robot, "robot")
    sp = load(surface, "surface")
    params: dict[str, Any] = {}
    params.update(rp.params)
    params.update(sp.params)
    params.update(rp.surface_params.get(label(surface), {}))
    volts = check_voltage(voltage if voltage is not None else
                          float(params.get("supply_v", DEFAULT_VOLTAGE)))
    params["supply_v"] = volts
    if overrides:
        check_params(overrides, "overrides")
        params.update(overrides)
    if sets:
        from . import params as registry

        for name, value in sets.items():
            registry.get(name).check(value)
        params = registry.apply_values(params, sets)
        if "supply_v" in sets:
            volts = check_voltage(float(sets["supply_v"]))
    return Resolved(robot, surface, volts, params, dict(sets or {}))


def _field_types() -> dict[str, Any]:
    return dict(SimParams._fields_)


def check_params(params: dict[str, Any], where: str) -> None:
    """Every key must be a sim_params_t field with a value of the right shape."""
    types = _field_types()
    for key, value in params.items():
        ctype = types.get(key)
        if ctype is None:
            raise UsageError(f"{where}: '{key}' is not a field of sim_params_t",
                             "see hil_sim/csrc/sim_api.h for the field names")
        if issubclass(ctype, C.Array):
            if not isinstance(value, list) or len(value) != ctype._length_:
                raise UsageError(f"{where}: '{key}' needs a list of {ctype._length_} numbers",
                                 "give one value per mechanism [rear, front] or per material")
            if not all(_is_number(v) for v in value):
                raise UsageError(f"{where}: '{key}' has a value that is not a number",
                                 "use plain numbers")
        elif not _is_number(value):
            raise UsageError(f"{where}: '{key}' = {value!r} is not a number", "use a plain number")


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def apply(params: dict[str, Any], struct: SimParams) -> SimParams:
    """Write the overrides into a sim_params_t (ints stay ints, doubles become floats)."""
    types = _field_types()
    for key, value in params.items():
        ctype = types[key]
        if issubclass(ctype, C.Array):
            elem = ctype._type_
            arr = getattr(struct, key)
            for i, v in enumerate(value):
                arr[i] = int(v) if elem is C.c_int else float(v)
        else:
            setattr(struct, key, int(value) if ctype is C.c_int else float(value))
    return struct


SURFACE_KEYS = ("surface", "mu", "mu_lateral_df", "mu_lat_ratio", "mu_nap_ratio", "nap_dir_deg",
                "mu_var", "mu_var_len_mm")
