"""The back-end service (``sayhi serve``): sessions, consent, dialogue, persistence.

Pure parts (no I/O): ``_kb`` (knowledge-base format), ``_nlu`` (intent
matching), ``_dialogue`` (prompt, history, sentence limit), ``_experiment``
(block randomisation), ``_viewhub`` (the live view's in-memory state and
replay timeline). Edge parts: ``_llm`` (Ollama client), ``_db``
(SQLAlchemy + Alembic), ``_service`` (transactions), ``_api`` (FastAPI),
``_view`` (the live view at ``/view``, and its own small server for a robot
without a back-end).
"""

from sayhi.server._api import create_app
from sayhi.server._config import ServerConfig, default_data_dir, load_or_create_keys
from sayhi.server._db import create_db_engine, migrate
from sayhi.server._dialogue import PAPER_PROMPT, Turn, chat_messages, limit_sentences
from sayhi.server._experiment import CONDITIONS, assign_condition
from sayhi.server._kb import Intent, KnowledgeBase, KnowledgeBaseError, parse_knowledge_base
from sayhi.server._llm import LLMUnavailable, OllamaClient, OllamaOptions
from sayhi.server._manager import (
    Answer,
    DialogueManager,
    load_knowledge_base,
    shipped_knowledge_base,
)
from sayhi.server._nlu import DEFAULT_THRESHOLD, IntentMatch, IntentMatcher, guess_language
from sayhi.server._service import ConflictError, NotFoundError, Service
from sayhi.server._view import ViewServer, create_view_app
from sayhi.server._viewhub import ViewEventError, ViewHub, ViewHubOptions

__all__ = [
    "CONDITIONS",
    "DEFAULT_THRESHOLD",
    "PAPER_PROMPT",
    "Answer",
    "ConflictError",
    "DialogueManager",
    "Intent",
    "IntentMatch",
    "IntentMatcher",
    "KnowledgeBase",
    "KnowledgeBaseError",
    "LLMUnavailable",
    "NotFoundError",
    "OllamaClient",
    "OllamaOptions",
    "ServerConfig",
    "Service",
    "Turn",
    "ViewEventError",
    "ViewHub",
    "ViewHubOptions",
    "ViewServer",
    "assign_condition",
    "chat_messages",
    "create_app",
    "create_db_engine",
    "create_view_app",
    "default_data_dir",
    "guess_language",
    "limit_sentences",
    "load_knowledge_base",
    "load_or_create_keys",
    "migrate",
    "parse_knowledge_base",
    "shipped_knowledge_base",
]
