"""One module per result page of ``docs/``: each names the benchmark results it reads
(``SOURCES``, files ``docs/results/<name>.json``), renders the page (``render``) and, where
the page shows plots, writes them (``plots``)."""

from __future__ import annotations

from types import ModuleType

from . import (
    designer,
    inner_loop,
    landscape,
    learned,
    main_job,
    meta_step,
    numerics,
    pruning,
    sandbox,
    search_efficiency,
    seeds,
    soaks,
    surrogate,
)

PAGES: dict[str, ModuleType] = {
    module.__name__.rsplit(".", 1)[-1]: module
    for module in (
        main_job,
        inner_loop,
        meta_step,
        search_efficiency,
        landscape,
        designer,
        seeds,
        surrogate,
        learned,
        pruning,
        soaks,
        sandbox,
        numerics,
    )
}
"""Page name (``docs/<name>.md``) -> its module, in the order the README lists them."""

RESULTS: dict[str, str] = {}
"""Result name -> the first page that shows it (a result may feed several pages)."""
for _page, _module in PAGES.items():
    for _source in _module.SOURCES:
        RESULTS.setdefault(_source, _page)
