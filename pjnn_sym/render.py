"""The package's templates: the fixed text of the C, assembler, linker, Make and CMake files that
pjnn_sym writes (the API, demo and build files of a generated folder, its MCU demo, the batch
runner) lives in ``pjnn_sym/templates/`` and is filled in by :func:`render`.

A template is the text of one generated file, or a fragment of one that only some designs have
(``templates/api/``, ``templates/make/``), with ``@KEY@`` placeholders (capital letters and
``_``). The Python side computes the values (names, numbers, generated macro lines) and joins
the fragments; the templates hold no logic.
"""

from __future__ import annotations

import re
from importlib import resources

_PLACEHOLDER = re.compile(r"@[A-Z_]+@")


def render(template: str, **values) -> str:
    """The package template ``templates/<template>`` (a ``/``-separated path below
    ``templates/``, e.g. ``"mcu/main.c"``) with every ``@KEY@`` replaced by ``values[KEY]``;
    raises if a placeholder is left or a value is unused."""
    path = resources.files("pjnn_sym").joinpath("templates")
    for part in template.split("/"):
        path = path.joinpath(part)
    text = path.read_text(encoding="utf-8")
    for key, value in values.items():
        mark = f"@{key}@"
        if mark not in text:
            raise KeyError(f"template {template}: no placeholder {mark}")
        text = text.replace(mark, str(value))
    left = _PLACEHOLDER.findall(text)
    if left:
        raise KeyError(f"template {template}: placeholders {sorted(set(left))} have no value")
    return text
