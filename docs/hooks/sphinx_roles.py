"""Griffe extension for the API reference: the docstrings of jaxpd are written with Sphinx roles
(``:func:`simulate```, ``:class:`jaxpd.Settings```), which Markdown would print literally; this
writes each as inline code (``simulate``, ``jaxpd.Settings``), and leaves the rest of a docstring
as it is."""

from __future__ import annotations

import re

import griffe

_ROLE = re.compile(r":(?:func|class|mod|meth|data|attr|exc|obj|const):`~?([^`]+)`")


class SphinxRoles(griffe.Extension):
    def on_instance(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(r"`\1`", obj.docstring.value)
