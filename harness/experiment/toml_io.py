"""TOML in and out for experiment configs: values coerced by the dataclasses' type
annotations on the way in, and a tiny writer (strings, numbers, booleans, flat lists, one
level of tables) on the way out, whose text ``load_config`` reads back to an equal config.

The writer's text is hashed into a results folder's identity
(``ExperimentConfig.identity``), so its key order is part of the format.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from typing import Any

from harness.core import validate
from harness.core.errors import ConfigError
from harness.experiment.sections import OPTIONAL_SECTIONS, SECTIONS, section_fields, stage_classes


# ---------------------------------------------------------------------------------------
# coercion by type annotation
# ---------------------------------------------------------------------------------------
def type_name(v: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a table"}.get(type(v), type(v).__name__)


def check_keys(given, valid, prefix: str) -> None:
    valid = list(valid)
    for key in given:
        if key not in valid:
            hint = validate.suggest(key, valid, cutoff=0.5)
            where = f"{prefix}.{key}" if prefix else f"[{key}]"
            what = "key" if prefix else "section"
            raise ConfigError(f"{where}: unknown {what}; {hint}valid {what}s"
                              f"{' in [' + prefix + ']' if prefix else ''}: {', '.join(valid)}")


def coerce(value: Any, tp: Any, path: str) -> Any:
    """Check a TOML value against a type annotation; lists become tuples.

    Supports bool, int, float, str, ``X | None``, ``Literal[...]``, ``tuple[X, ...]``,
    fixed-length tuples and ``tuple[tuple[str, X], ...]`` written as an inline table.
    """
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        errors = []
        for a in inner:
            try:
                return coerce(value, a, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0])
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path} = {value!r} is unknown; choose one of "
                              f"{', '.join(map(str, args))}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {type_name(value)} ({value!r})")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {type_name(value)} ({value!r})")
        if math.isnan(value):  # inf may be meaningful (the owner's range check decides)
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {type_name(value)} ({value!r})")
        return value
    if origin is tuple:
        pairs = len(args) == 2 and args[1] is Ellipsis \
            and typing.get_origin(args[0]) is tuple and len(typing.get_args(args[0])) == 2
        if pairs:  # {name = value} inline table
            if not isinstance(value, dict):
                raise ConfigError(f"{path}: expected an inline table {{name = value}}, got "
                                  f"{type_name(value)} ({value!r})")
            kt, vt = typing.get_args(args[0])
            return tuple((coerce(k, kt, path), coerce(v, vt, f"{path}.{k}"))
                         for k, v in value.items())
        if not isinstance(value, list):
            raise ConfigError(f"{path}: expected a list, got {type_name(value)} ({value!r})")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], f"{path}[{i}]") for i, v in enumerate(value))
        if args and len(value) != len(args):
            raise ConfigError(f"{path}: expected a list of {len(args)} values, got "
                              f"{len(value)} ({value!r})")
        return tuple(coerce(v, a, f"{path}[{i}]") for i, (v, a) in
                     enumerate(zip(value, args or [Any] * len(value), strict=True)))
    return value


def translate_error(exc: Exception, sections: dict[str, str]) -> ConfigError:
    """An owner's validation error re-raised with the TOML key path it is about."""
    msg = str(exc)
    for name in sorted(sections, key=len, reverse=True):
        if msg.startswith(name) and not msg[len(name):len(name) + 1].isalnum() \
                and msg[len(name):len(name) + 1] != "_":
            return ConfigError(f"{sections[name]}.{msg}")
    for name in sorted(sections, key=len, reverse=True):
        if name in msg:
            return ConfigError(f"{sections[name]}.{name}: {msg}")
    secs = "/".join(sorted(set(sections.values())))
    return ConfigError(f"[{secs}]: {msg}")


# ---------------------------------------------------------------------------------------
# a tiny TOML writer (strings, numbers, booleans, flat lists; one level of tables)
# ---------------------------------------------------------------------------------------
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        esc = v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{esc}"'
    if isinstance(v, list | tuple):
        if v and all(isinstance(x, tuple) and len(x) == 2 and isinstance(x[0], str)
                     for x in v):
            return "{" + ", ".join(f"{a} = {_toml_value(b)}" for a, b in v) + "}"
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if hasattr(v, "value") and not callable(v.value):  # an enum: its user-facing value
        return _toml_value(v.value)
    raise TypeError(f"cannot write {type(v).__name__} to TOML: {v!r}")


def _section_values(cfg: Any, section: str) -> list[tuple[str, Any]]:
    holders = {"SweepSection": cfg.sweep, "ObjectsSection": cfg.objects,
               "PlannerSweep": cfg.planner, "FrictionSection": cfg.friction,
               "PlanConfig": cfg.plan, "ScoreConfig": cfg.score, "SceneConfig": cfg.scene,
               "HandConfig": cfg.scene.hand, "ShakeConfig": cfg.shake, "CoacdParams": cfg.coacd,
               "CommonGraspConfig": cfg.common_grasp}
    from harness.sim.protocol import PARTS
    holders |= {cls.__name__: getattr(cfg.shake, attr) for attr, cls in PARTS}
    items = []
    for cls, names in section_fields(section):
        obj = holders[cls.__name__]
        for n in names:
            v = getattr(obj, n)
            if section == "objects" and n == "names":  # resolved: reloads from anywhere
                v = tuple(cfg.object_source(x) for x in v)
            items.append((n, v))
    return _simulation_order(items) if section == "simulation" else items


# Keys of [simulation] that a results folder's config.toml writes next to the grip
# controller's key (before it, after it), not with the rest of the hand.
_GRIP_KEYS = ("grip_force_n", "controller", "finger")


def _simulation_order(items: list[tuple[str, Any]]) -> list[tuple[str, Any]]:
    """[simulation]'s (key, value)s in config.toml's order: the hand's fingertip keys where
    SceneConfig declares ``hand``, ``grip_force_n`` / ``finger`` around ``controller``.

    The text is hashed into a results folder's identity (``ExperimentConfig.identity``),
    so the order stays the one of the configs written before the hand had its own config
    (a folder written then still resumes).
    """
    st = stage_classes()
    hand = {f.name for f in dataclasses.fields(st["HandConfig"])}
    scene_names = [f.name for f in dataclasses.fields(st["SceneConfig"])]
    before_hand = set(scene_names[:scene_names.index("hand")])
    values = dict(items)
    scene = [k for k, _ in items if k not in hand and k in scene_names]
    fingertip = [k for k, _ in items if k in hand and k not in _GRIP_KEYS]
    shake = [k for k, _ in items if k not in hand and k not in scene_names]
    at = sum(k in before_hand for k in scene)
    order = (scene[:at] + fingertip + scene[at:] + list(_GRIP_KEYS)
             + [k for k in shake if k not in _GRIP_KEYS])
    return [(k, values[k]) for k in order]


def to_toml(cfg: Any, header: str = "") -> str:
    """The resolved config as TOML text (``None`` values are written as comments).

    Args:
        cfg: an ``ExperimentConfig`` (harness.experiment.config, which imports this module).
        header: lines written first, as TOML comments.
    """
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    for section in SECTIONS + tuple(s for s in OPTIONAL_SECTIONS
                                    if getattr(cfg, s) is not None):
        lines.append(f"\n[{section}]")
        for k, v in _section_values(cfg, section):
            if v is None:
                lines.append(f"# {k} = (none)")
            elif isinstance(v, tuple) and not v and k in ("iterations", "plan_times_s"):
                lines.append(f"{k} = {{}}")
            else:
                lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines).lstrip("\n") + "\n"
