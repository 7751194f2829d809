"""A Griffe extension for the API pages (mkdocs.yml): the docstrings' Sphinx roles
(:class:`Scenario`, :func:`~orchestrator.run.check_output`) shown as inline code, as Sphinx
would show them (``~`` keeps the last name only), instead of as raw text."""
from __future__ import annotations

import re

import griffe

_ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc|obj|const):`(?P<tilde>~?)(?P<target>[^`]+)`")


def _code(m: re.Match) -> str:
    target = m["target"]
    return f"`{target.rsplit('.', 1)[-1] if m['tilde'] else target}`"


class SphinxRoles(griffe.Extension):
    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(_code, obj.docstring.value)
