"""Command-line flags generated from declared config fields (harness.core.params).

A command that runs a stage calls ``add_flags`` with the stage's configs; each declared
field becomes one flag named after its TOML key (or the declaration's ``flag``), typed by
its annotation (a bool is ``--x / --no-x``, a tuple takes its values after the flag, a
field with choices lists them, ``X | None`` is an X), its help the declaration's with the
unit, the default and the TOML key. A command whose default differs from the config's
(`harness plan`'s budget) names its own in ``defaults``, the text ``--help`` shows.
``given(args, owners)`` reads back the flags that were set, per owner, for the configs'
own constructors (which validate them); nothing here holds a default.
"""

from __future__ import annotations


def flag_of(field) -> str:
    """The flag of a declared field: its declaration's, else --the-key-name."""
    p = field.metadata["param"]
    return p.flag or f"--{field.name.replace('_', '-')}"


def add_flags(parser, owners, skip=frozenset(), defaults=None) -> None:
    """One flag per declared field of each ``(owner, config class)`` (dest
    ``owner__field``), except the fields named in ``skip``; ``defaults``: {field: the
    default ``--help`` names} where the command's differs from the config's."""
    import argparse
    import types
    import typing

    from harness.core.params import CHOICE, declared, default_text
    defaults = defaults or {}
    for owner, cls in owners:
        hints = typing.get_type_hints(cls)
        section = getattr(cls, "SECTION", "")
        for f, p in declared(cls):
            if f.name in skip:
                continue
            hint = hints[f.name]
            if typing.get_origin(hint) in (typing.Union, types.UnionType):  # X | None
                hint = next(a for a in typing.get_args(hint) if a is not type(None))
            args = typing.get_args(hint)
            unit = f"{p.unit}; " if p.unit else ""
            default = defaults.get(f.name, default_text(f.default))
            key = f"; [{section}] {f.name}" if section else ""  # (no section: flags only)
            kw: dict = {"dest": f"{owner}__{f.name}", "default": None,
                        "help": f"{p.help} ({unit}default {default}{key})"}
            if hint is bool:
                kw["action"] = argparse.BooleanOptionalAction
            elif typing.get_origin(hint) is tuple:
                kw["type"] = args[0]
                kw["nargs"] = 2 if len(args) == 2 and args[1] is not Ellipsis else "*"
            else:
                kw["type"] = hint if hint in (int, float, str) else float
            if p.kind == CHOICE:
                kw["choices"] = p.allowed_values()
            elif "type" in kw:
                kw["metavar"] = {int: "N", str: "S"}.get(kw["type"], "F")
            parser.add_argument(flag_of(f), **kw)


def given(args, owners, skip=frozenset()) -> dict[str, dict]:
    """{owner: {field: value}} of the flags ``add_flags`` made that were given."""
    from harness.core.params import declared
    out: dict[str, dict] = {owner: {} for owner, _ in owners}
    for owner, cls in owners:
        for f, _ in declared(cls):
            v = None if f.name in skip else getattr(args, f"{owner}__{f.name}")
            if v is not None:
                out[owner][f.name] = tuple(v) if isinstance(v, list) else v
    return out
