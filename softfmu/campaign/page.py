"""The campaign report's two renderings, ``report.md`` and ``report.html``, from one context.

``report._context`` gathers what the report says as plain values (numbers already
formatted); two Jinja2 templates (``templates/``) render it.  The HTML environment escapes
every value (autoescaping): a description, a parameter value or a run's message is text,
never markup.
"""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import jinja2

_LOADER = jinja2.FileSystemLoader(Path(__file__).with_name("templates"))
_MD_ENV = jinja2.Environment(
    loader=_LOADER, autoescape=False, keep_trailing_newline=True, undefined=jinja2.StrictUndefined
)
_HTML_ENV = jinja2.Environment(
    loader=_LOADER, autoescape=True, keep_trailing_newline=True, undefined=jinja2.StrictUndefined
)


def markdown(ctx: dict[str, Any]) -> str:
    """``report.md`` (the figures beside it)."""
    return _MD_ENV.get_template("report.md.j2").render(ctx)


def html(ctx: dict[str, Any], figures: dict[str, bytes]) -> str:
    """``report.html``: self-contained (the figures embedded), every value escaped."""
    figs = [
        {"name": f["name"], "base64": base64.b64encode(figures[f["name"]]).decode()} for f in ctx["figures"]
    ]
    return _HTML_ENV.get_template("report.html.j2").render({**ctx, "figures": figs})


def target_name(scenario: str | None, ssp: str | None) -> tuple[str, str]:
    """("scenario", its file's stem) or ("SSP", its path)."""
    return ("scenario", Path(scenario).name) if scenario else ("SSP", str(ssp))
