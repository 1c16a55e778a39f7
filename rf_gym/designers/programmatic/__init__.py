"""The programmatic designer: offline, seeded reward design from a grammar of weighted terms.

No LLM: every candidate is a list of :class:`Term` objects drawn from what the task's state
variables look like, turned into readable reward code. Modules, bottom up:

- ``terms``: the :class:`Term` dataclass, its stored (JSON) form and the well-formedness check;
- ``prose``: component names and the prose that describes terms in design thoughts;
- ``variables``: what each state variable is for, guessed from its name and description;
- ``sampling``: seeded draws of new terms and fresh candidates from those readings;
- ``feedback_reading``: a node's terms, and what its feedback (as data) says about each;
- ``diagnosis``: what went wrong in a node's training, and the change that addresses it;
- ``tuning``: seeded tweaks of a term's numbers;
- ``mutation``: parameter and mechanism mutations of one node's terms;
- ``recombination``: crossover, path reasoning and different thought over several nodes;
- ``codegen``: the Python source of ``compute_reward`` for a list of terms;
- ``self_verify``: the surrogate score that rates a candidate before training;
- ``designer``: :class:`ProgrammaticDesigner`, which maps each operator onto the above.
"""

from __future__ import annotations

from rf_gym.designers.programmatic.designer import ProgrammaticDesigner
from rf_gym.designers.programmatic.terms import Term

__all__ = ["ProgrammaticDesigner", "Term"]
