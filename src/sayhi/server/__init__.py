"""The back-end service (``sayhi serve``): sessions, consent, dialogue, persistence.

Pure parts (no I/O): ``_kb`` (knowledge-base format), ``_nlu`` (intent
matching), ``_dialogue`` (prompt, history, answer limits), ``_experiment``
(block randomisation), ``_viewhub`` (the live view's in-memory state and
replay timeline). Edge parts: ``_llm`` (Ollama client), ``_db``
(SQLAlchemy + Alembic), ``_service`` (transactions; its parts per resource
``_presence``, ``_sessions``, ``_utterances``, ``_events``, ``_admin``),
``_edge`` (request limits), ``_logsafe`` (log filter), ``_auth`` (keys and
roles, the live view's too), ``_api`` (the FastAPI app) and its routers
``_api_*``, ``_view`` (the live view at ``/view``, and its own small server
for a robot without a back-end). The paper's station: ``_station``
(recording settings, recordings, tablet tokens in the service), ``_media``
(the recordings' files), ``_tablet`` (the visitor's tablet at ``/tablet``),
``_errors`` (the service's errors).

The names below are imported on first use, so ``sayhi --help`` and the
CLI's option defaults (read from :class:`ServerConfig`) do not load
FastAPI, SQLAlchemy and scikit-learn.
"""

from __future__ import annotations

from sayhi._lazy import lazy_face

_HOMES = {
    "create_app": "_api",
    "ServerConfig": "_config",
    "default_data_dir": "_config",
    "load_or_create_keys": "_config",
    "load_or_create_viewer_key": "_config",
    "private_folder": "_config",
    "create_db_engine": "_db",
    "migrate": "_db",
    "safe_url": "_db",
    "header_timeout_protocol": "_header_timeout",
    "PAPER_PROMPT": "_dialogue",
    "Turn": "_dialogue",
    "chat_messages": "_dialogue",
    "limit_chars": "_dialogue",
    "limit_sentences": "_dialogue",
    "CONDITIONS": "_experiment",
    "assign_condition": "_experiment",
    "Intent": "_kb",
    "KnowledgeBase": "_kb",
    "KnowledgeBaseError": "_kb",
    "parse_knowledge_base": "_kb",
    "LLMUnavailable": "_llm",
    "OllamaClient": "_llm",
    "OllamaOptions": "_llm",
    "Answer": "_manager",
    "DialogueManager": "_manager",
    "LLMBusy": "_manager",
    "load_knowledge_base": "_manager",
    "shipped_knowledge_base": "_manager",
    "DEFAULT_THRESHOLD": "_nlu",
    "IntentMatch": "_nlu",
    "IntentMatcher": "_nlu",
    "guess_language": "_nlu",
    "ConflictError": "_service",
    "NotFoundError": "_service",
    "Service": "_service",
    "ViewServer": "_view",
    "create_view_app": "_view",
    "DemoVisit": "_viewdemo",
    "demo_policy": "_viewdemo",
    "replay_visit": "_viewdemo",
    "ViewEventError": "_viewhub",
    "ViewHub": "_viewhub",
    "ViewHubOptions": "_viewhub",
}

__all__ = sorted(_HOMES)

__getattr__, __dir__ = lazy_face(__name__, _HOMES)
