"""Designers: who writes each candidate's design thought and reward code.

``ProgrammaticDesigner`` (offline, the default) and ``LLMDesigner`` (any OpenAI-compatible
endpoint) implement one :class:`Designer` interface. Importing this package does not import
the ``openai`` SDK; building an ``OpenAIBackend`` does.
"""

from __future__ import annotations

from rf_gym.designers.backends import (
    DEFAULT_PRICES,
    ChatBackend,
    ChatReply,
    LLMError,
    OpenAIBackend,
    ResponseCache,
)
from rf_gym.designers.base import (
    Attempt,
    Designer,
    DesignRequest,
    Proposal,
    Usage,
)
from rf_gym.designers.llm import LLMDesigner
from rf_gym.designers.programmatic import ProgrammaticDesigner

__all__ = [
    "DEFAULT_PRICES",
    "Attempt",
    "ChatBackend",
    "ChatReply",
    "DesignRequest",
    "Designer",
    "LLMDesigner",
    "LLMError",
    "OpenAIBackend",
    "ProgrammaticDesigner",
    "Proposal",
    "ResponseCache",
    "Usage",
]
