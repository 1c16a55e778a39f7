"""The page of a report: one self-contained HTML file (no network at view time).

The CSS and the script are the package files ``assets/report.css`` and ``assets/report.js``,
inlined into the page; ``report.py`` gives the body and the data.
"""

from __future__ import annotations

import functools
import string
from importlib import resources

PAGE = string.Template("""<!doctype html>
<html lang="en"><head><meta charset="utf-8">$refresh<title>$title</title>
<style>$css</style></head>
<body>$body
<script id="data" type="application/json">$data</script>
<script>$script</script>
</body></html>
""")


@functools.cache
def asset(name: str) -> str:
    """The text of ``assets/<name>``."""
    return resources.files("rf_gym.lab").joinpath("assets", name).read_text(encoding="utf-8")


def render(title: str, body: str, data: str, refresh_seconds: int | None = None,
           script: bool = True) -> str:
    """The page; with ``refresh_seconds`` it reloads itself (a run still going on)."""
    refresh = f'<meta http-equiv="refresh" content="{refresh_seconds}">' if refresh_seconds \
        else ""
    return PAGE.substitute(title=title, body=body, data=data, css=asset("report.css"),
                           refresh=refresh, script=asset("report.js") if script else "")
