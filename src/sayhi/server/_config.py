"""The server's configuration: one frozen object, checked once."""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path

from sayhi.errors import ConfigError
from sayhi.server._dialogue import PAPER_PROMPT
from sayhi.server._llm import OllamaOptions

__all__ = ["ServerConfig", "default_data_dir", "load_or_create_keys", "load_or_create_viewer_key"]


def default_data_dir() -> Path:
    """Where ``sayhi serve`` keeps its database and keys with no set-up."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "sayhi"


@dataclass(frozen=True)
class ServerConfig:
    """Everything the back-end needs to run.

    Parameters
    ----------
    database_url : str
        ``sqlite:///path.db`` (embedded default) or ``postgresql+psycopg://...``.
    robot_key, admin_key : str
        The two API keys (at least 16 characters, different from each other).
    viewer_key : str or None
        A read-only key for the live view at ``/view`` (the admin key opens it too).
    knowledge_base : Path, optional
        A knowledge-base YAML file; default: the shipped museum starter.
    llm : OllamaOptions or None
        The Ollama fallback; None answers uncovered questions with the fixed answer.
    prompt : str
        System prompt of the LLM (the paper's by default).
    max_sentences : int
        Longest LLM answer, in sentences.
    history_turns : int
        How many earlier utterances the LLM sees.
    experiment : bool
        Assign greet-first / listen-first at random (the field study); off for
        normal operation.
    experiment_seed, block_size : int
        Block randomisation's seed (recorded with each session) and block length.
    retention_days : float
        Sessions older than this are removed by the purge.
    purge_every_h : float
        Run the purge at start and then every so many hours (0: only on request).
    consent_ttl_s : float
        How long a buzzer press stays valid without a session.
    max_body_bytes : int
        Largest accepted request body.
    """

    database_url: str
    robot_key: str = field(repr=False)
    admin_key: str = field(repr=False)
    knowledge_base: Path | None = None
    llm: OllamaOptions | None = OllamaOptions()
    prompt: str = PAPER_PROMPT
    max_sentences: int = 2
    history_turns: int = 10
    experiment: bool = False
    experiment_seed: int = 0
    block_size: int = 4
    retention_days: float = 30.0
    purge_every_h: float = 24.0
    consent_ttl_s: float = 300.0
    max_body_bytes: int = 64 * 1024
    viewer_key: str | None = field(default=None, repr=False)

    def __post_init__(self):
        names = ("robot_key", "admin_key") + (("viewer_key",) if self.viewer_key else ())
        for name in names:
            if len(getattr(self, name)) < 16:
                raise ConfigError(f"{name} must be at least 16 characters long")
        keys = [getattr(self, name).encode() for name in names]
        if any(secrets.compare_digest(a, b) for i, a in enumerate(keys) for b in keys[i + 1 :]):
            raise ConfigError(f"{', '.join(names)} must all differ")
        checks = {
            "max_sentences": self.max_sentences >= 1,
            "history_turns": self.history_turns >= 0,
            "experiment_seed": self.experiment_seed >= 0,
            "block_size": self.block_size >= 2 and self.block_size % 2 == 0,
            "retention_days": self.retention_days > 0,
            "purge_every_h": self.purge_every_h >= 0,
            "consent_ttl_s": self.consent_ttl_s > 0,
            "max_body_bytes": self.max_body_bytes >= 1024,
        }
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"{name} has an invalid value: {getattr(self, name)!r}")
        if self.llm is not None and (self.llm.timeout_s <= 0 or self.llm.max_tokens < 1):
            raise ConfigError("LLM timeout must be > 0 s and max tokens >= 1")
        if not self.prompt.strip():
            raise ConfigError("the LLM prompt must not be empty")


def load_or_create_keys(path: Path) -> tuple[str, str]:
    """Read the robot and admin keys from ``path``, creating random ones if absent.

    The file is written with owner-only permissions, atomically.

    Raises
    ------
    ConfigError
        If the file exists but is not a JSON object with both keys.
    """
    if path.exists():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            return str(data["robot_key"]), str(data["admin_key"])
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            raise ConfigError(
                f"key file '{path}' is not valid (expected JSON with robot_key and admin_key); "
                "fix or delete it to create new keys"
            ) from exc
    keys = {"robot_key": secrets.token_urlsafe(24), "admin_key": secrets.token_urlsafe(24)}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        json.dump(keys, fh)
    os.replace(tmp, path)
    return keys["robot_key"], keys["admin_key"]


def load_or_create_viewer_key(path: Path) -> str:
    """The live view's read-only key from the key file, added to it if absent.

    Call after :func:`load_or_create_keys` (the file then exists); the file
    keeps owner-only permissions and is replaced atomically.

    Raises
    ------
    ConfigError
        If the file is not a JSON object.
    """
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(data, dict):
            raise TypeError
    except (OSError, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"key file '{path}' is not valid JSON; fix or delete it") from exc
    if isinstance(data.get("viewer_key"), str):
        return data["viewer_key"]
    data["viewer_key"] = secrets.token_urlsafe(24)
    tmp = path.with_suffix(".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        json.dump(data, fh)
    os.replace(tmp, path)
    return data["viewer_key"]
