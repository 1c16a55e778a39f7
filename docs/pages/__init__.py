"""One module per result page of ``docs/``: each names the benchmark results it reads
(``SOURCES``, files ``docs/results/<name>.json``), renders the page (``render``) and, where
the page shows plots, writes them (``plots``)."""

from __future__ import annotations

from types import ModuleType

from . import (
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

RESULTS: dict[str, str] = {
    source: page for page, module in PAGES.items() for source in module.SOURCES
}
"""Result name -> the page that shows it."""
