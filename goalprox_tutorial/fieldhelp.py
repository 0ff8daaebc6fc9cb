"""Help text for the config dataclasses, from the comments on their fields: the CLI's ``--help``
(``field_help``) and each class's docstring, which ``help()`` shows (``document_fields``)."""

from __future__ import annotations

import dataclasses
import inspect
import re


def field_help(cls: type) -> dict[str, str]:
    """The comments on each field of the dataclass ``cls`` (the lines above it and the one after
    it; not a heading, ``# --- ...``), as one text per field: the CLI's help text. A subclass's
    comments replace its base classes' on the fields it declares again."""
    helps, above = {}, []
    sources = [base for base in reversed(cls.__mro__) if dataclasses.is_dataclass(base)]
    for line in (line for base in sources for line in inspect.getsource(base).splitlines()):
        comment = re.fullmatch(r"    # (.*)", line)
        if comment and comment[1].startswith("--- "):  # a heading over a group of fields
            above = []
            continue
        if comment:
            above.append(comment[1])
            continue
        declared = re.fullmatch(r"    (\w+): [^=]+=.*?(?:  # (.*))?", line)
        if declared:
            helps[declared[1]] = " ".join([*above, *([declared[2]] if declared[2] else [])])
        above = []
    return helps


def document_fields(config: type, sections: dict[str, type], choices: dict[str, tuple[str, ...]]) -> None:
    """Append each field's default, allowed values (``choices``, by dotted name) and comment to the
    docstring of ``config`` and of each class in ``sections`` (name -> section dataclass)."""
    for cls, prefix in ((config, ""), *((section, f"{name}.") for name, section in sections.items())):
        helps, lines = field_help(cls), []
        for f in dataclasses.fields(cls):
            if not prefix and f.name in sections:
                name = sections[f.name].__name__
                lines.append(f"    {f.name}: {name} (its fields: help({name}))")
                continue
            allowed = f"; one of {list(choices[prefix + f.name])}" if prefix + f.name in choices else ""
            lines.append(f"    {f.name} = {f.default!r}{allowed}: {helps.get(f.name, '')}")
        cls.__doc__ = f"{(cls.__doc__ or '').rstrip()}\n\n    Fields:\n" + "\n".join(lines) + "\n"
