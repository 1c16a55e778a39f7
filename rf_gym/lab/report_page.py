"""The page of a report: one self-contained HTML file (no network at view time).

The CSS and the script are the package files ``assets/report.css`` and ``assets/report.js``,
inlined into the page; ``report.py`` gives the body and the data. The data is embedded as
JSON in a ``<script type="application/json">`` block by :func:`script_json`, the one way
data enters the page: a thought, a reward's code or a component name can then hold
``</script>`` or ``<!--<script>`` and still neither end the block nor open another script.
"""

from __future__ import annotations

import functools
import html
import string
from importlib import resources
from typing import Any

from rf_gym.training import jsonio

PAGE = string.Template("""<!doctype html>
<html lang="en"><head><meta charset="utf-8">$refresh<title>$title</title>
<style>$css</style></head>
<body>$body
<script id="data" type="application/json">$data</script>
<script>$script</script>
</body></html>
""")


SCRIPT_ESCAPES = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028",
                  "\u2029": "\\u2029"}
"""What :func:`script_json` writes for each character an HTML parser (``<``, ``>``, ``&``)
or an old JavaScript parser (the line and paragraph separators) reads as more than text."""


def script_json(data: Any) -> str:
    """``data`` as JSON that can stand inside a ``<script>`` element: no ``<``, ``>`` or
    ``&`` (written as the JSON escapes ``\\u003c``...; ``JSON.parse`` reads the same text
    back), so nothing in it ends the element or puts the parser in another state; no
    ``NaN`` or ``Infinity`` either (:func:`rf_gym.training.jsonio.dumps`)."""
    text = jsonio.dumps(data)
    return text.translate(str.maketrans(SCRIPT_ESCAPES))


@functools.cache
def asset(name: str) -> str:
    """The text of ``assets/<name>``."""
    return resources.files("rf_gym.lab").joinpath("assets", name).read_text(encoding="utf-8")


def render(title: str, body: str, data: Any, refresh_seconds: int | None = None,
           script: bool = True) -> str:
    """The page, with ``body`` (HTML) and ``data`` (for the script, see :func:`script_json`);
    with ``refresh_seconds`` it reloads itself (a run still going on)."""
    refresh = f'<meta http-equiv="refresh" content="{refresh_seconds}">' if refresh_seconds \
        else ""
    return PAGE.substitute(title=html.escape(title), body=body, data=script_json(data),
                           css=asset("report.css"), refresh=refresh,
                           script=asset("report.js") if script else "")
