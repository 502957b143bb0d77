"""A griffe extension for the docs site: Sphinx roles in the docstrings shown as code.

The package's docstrings name objects with Sphinx roles (``:class:`~hydro_gym.params.PlantParams```), which
``help()`` shows as they are and mkdocstrings would print verbatim; here each becomes inline code of the name
(its last part when the role has ``~``), and reST's double backticks become Markdown's single ones.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:mod|class|func|meth|attr|data|obj|exc|const):`(~?)([^`]+)`")
_DOUBLE = re.compile(r"(?<!`)``(?!`)([^`]+?)``(?!`)")  # may span a line break; not a ``` fence


def _plain(text: str) -> str:
    text = _ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", text)
    return _DOUBLE.sub(lambda m: f"`{m.group(1)}`", text)


class SphinxRolesAsCode(griffe.Extension):
    """Rewrite every docstring of every object griffe loads (see the module docstring)."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        """Rewrite ``obj``'s docstring in place."""
        if obj.docstring is not None:
            obj.docstring.value = _plain(obj.docstring.value)
