"""The server's configuration: one frozen object, checked once; the key file."""

from __future__ import annotations

import json
import os
import secrets
import stat
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path

from sayhi._option import option
from sayhi.errors import ConfigError
from sayhi.server._dialogue import PAPER_PROMPT
from sayhi.server._llm import OllamaOptions

__all__ = [
    "ServerConfig", "default_data_dir", "load_or_create_keys", "load_or_create_viewer_key",
    "private_folder",
]  # fmt: skip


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
        The API keys of the two roles (at least 16 characters, all different).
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
        How many earlier utterances the LLM sees (only these are read).
    llm_max_concurrent : int
        LLM calls in flight at once; one more is refused with 503 and
        ``Retry-After`` before anything is stored.
    match_max_concurrent : int
        Intent matches running at once, each in a worker thread on at most
        the first 300 characters (the others wait), so a flood of long
        questions cannot starve the event loop (``/health``) of the GIL.
    match_max_pending : int
        Intent matches running or waiting; one more is refused with 503 and
        ``Retry-After: 1`` before any work.
    worker_threads : int
        Threads for the blocking database work (the event loop keeps the
        rest); fewer threads contend less with the event loop for the GIL.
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
        How long a buzzer press stays valid without a session (the person
        leaving ends it earlier).
    max_body_bytes : int
        Largest accepted request body (413 beyond).
    max_json_depth : int
        Deepest accepted nesting of JSON arrays and objects in a body (422 beyond).
    body_timeout_s : float
        Time a client has to send its whole request body (408 and the
        connection closed beyond).
    header_timeout_s : float
        Time a client has to send a request line and headers, from connecting
        or from the previous response (the connection closed beyond). Enforced
        by the HTTP protocol ``sayhi serve`` gives uvicorn
        (:func:`sayhi.server._header_timeout.header_timeout_protocol`), not by
        the app.
    media_dir : Path or None
        Where the station's recordings of sessions are stored (one folder per
        session); None: ``media`` beside an SQLite database file, else
        ``media`` in the default data folder.
    media_max_bytes : int
        Largest accepted recording (413 beyond); uploads are streamed to disk.
    """

    database_url: str
    robot_key: str = field(repr=False)
    admin_key: str = field(repr=False)
    knowledge_base: Path | None = option(
        None, "Knowledge-base YAML (default: shipped starter).", flag="--kb"
    )
    llm: OllamaOptions | None = OllamaOptions()
    prompt: str = option(
        PAPER_PROMPT, "LLM system prompt.", envvar="SAYHI_LLM_PROMPT", show_default="the paper's"
    )
    max_sentences: int = 2
    history_turns: int = option(10, "Earlier utterances the LLM sees.", min=0)
    llm_max_concurrent: int = option(16, "LLM calls at once; one more is 503 + Retry-After.", min=1)
    match_max_concurrent: int = 1
    match_max_pending: int = 64
    worker_threads: int = option(16, "Threads for database work.", min=1)
    experiment: bool = option(
        False, "Assign greet-first / listen-first at random (block randomisation)."
    )
    experiment_seed: int = option(
        0,
        "Seed of the block randomisation (recorded).",
        flag="--seed",
        envvar="SAYHI_EXPERIMENT_SEED",
        min=0,
    )
    block_size: int = option(4, "Block length of the randomisation (even).", min=2)
    retention_days: float = option(30.0, "Purge removes sessions older than this.")
    purge_every_h: float = option(
        24.0,
        "Hours between automatic purges, the first at start (0: off).",
        flag="--purge-every",
        min=0,
    )
    consent_ttl_s: float = option(
        300.0,
        "Seconds a buzzer press stays valid (the person leaving ends it).",
        flag="--consent-ttl",
    )
    max_body_bytes: int = option(
        64 * 1024, "Largest request body in KiB.", flag="--max-body-kib", scale=1024, min=1
    )
    max_json_depth: int = option(32, "Deepest JSON nesting of a request body.", min=2)
    body_timeout_s: float = option(
        10.0, "Seconds a client has to send a request body (then 408).", flag="--body-timeout"
    )
    header_timeout_s: float = option(
        10.0,
        "Seconds a client has to send a request line and headers, from connecting or "
        "from the previous response (then the connection is closed: slowloris).",
        flag="--header-timeout",
    )
    viewer_key: str | None = field(default=None, repr=False)
    media_dir: Path | None = option(
        None,
        "Folder of the stations' session recordings, one folder per session (default: "
        "media/ beside the SQLite database, or in the default data folder with another "
        "database).",
    )
    media_max_bytes: int = option(
        500 * 1024 * 1024,
        "Largest recording the back-end accepts, in MiB (413 beyond; "
        "uploads are streamed to disk).",
        flag="--media-max-mib",
        scale=1024 * 1024,
        min=1,
    )

    def __post_init__(self):
        keys = self.api_keys()
        for role, key in keys.items():
            if len(key) < 16:
                raise ConfigError(f"{role}_key must be at least 16 characters long")
        values = list(keys.values())
        for i, a in enumerate(values):
            if any(secrets.compare_digest(a.encode(), b.encode()) for b in values[i + 1 :]):
                raise ConfigError(f"{', '.join(r + '_key' for r in keys)} must all differ")
        checks = {
            "max_sentences": self.max_sentences >= 1,
            "history_turns": self.history_turns >= 0,
            "llm_max_concurrent": self.llm_max_concurrent >= 1,
            "match_max_concurrent": self.match_max_concurrent >= 1,
            "match_max_pending": self.match_max_pending >= 1,
            "worker_threads": self.worker_threads >= 1,
            "experiment_seed": self.experiment_seed >= 0,
            "block_size": self.block_size >= 2 and self.block_size % 2 == 0,
            "retention_days": self.retention_days > 0,
            "purge_every_h": self.purge_every_h >= 0,
            "consent_ttl_s": self.consent_ttl_s > 0,
            "max_body_bytes": self.max_body_bytes >= 1024,
            "max_json_depth": self.max_json_depth >= 2,
            "body_timeout_s": self.body_timeout_s > 0,
            "header_timeout_s": self.header_timeout_s > 0,
            "media_max_bytes": self.media_max_bytes >= 1,
        }
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"{name} has an invalid value: {getattr(self, name)!r}")
        llm = self.llm
        if llm is not None and (llm.timeout_s <= 0 or llm.max_tokens < 1 or llm.max_chars < 1):
            raise ConfigError("LLM timeout must be > 0 s, max tokens and max chars >= 1")
        if not self.prompt.strip():
            raise ConfigError("the LLM prompt must not be empty")

    def api_keys(self) -> dict[str, str]:
        """The API key of each role, by role name (the roles ``_auth`` knows).

        A new role (e.g. a read-only ``viewer``) is one more field and one more
        entry here; the routes name the roles they admit.
        """
        keys = {"robot": self.robot_key, "admin": self.admin_key}
        if self.viewer_key:
            keys["viewer"] = self.viewer_key
        return keys

    def media_folder(self) -> Path:
        """Where recordings go: ``media_dir``, or ``media`` in the server's data folder.

        The data folder is the SQLite database's folder, or
        :func:`default_data_dir` for PostgreSQL.
        """
        if self.media_dir is not None:
            return Path(self.media_dir)
        prefix = "sqlite:///"
        if self.database_url.startswith(prefix) and ":memory:" not in self.database_url:
            return (
                Path(self.database_url[len(prefix) :].split("?")[0]).expanduser().parent / "media"
            )
        return default_data_dir() / "media"

    @classmethod
    def default(cls, name: str):
        """The default of field ``name`` (the CLI's defaults come from here)."""
        return next(f.default for f in fields(cls) if f.name == name)


#: The folder made inside a data folder that others may read or write.
PRIVATE_SUBFOLDER = "sayhi-private"


def private_folder(path: Path) -> Path:
    """The folder to keep the database and keys in: ``path``, or a private one inside it.

    A missing ``path`` is created 0700 (parents with the default mode). An
    existing one keeps its mode (it was forced to 0700 before, even a 1777
    one): if only its owner can use it, it is the answer; if others may read
    or write it, the answer is :data:`PRIVATE_SUBFOLDER` inside it, created
    0700 or, if there, accepted only as a real folder of this user that
    nobody else may use.

    Returns
    -------
    Path
        Where the server's files go.

    Raises
    ------
    ConfigError
        If ``path`` is not a folder, or the private folder inside it is not
        private (someone else's, a link, or open to others).
    """
    if not path.exists():
        path.mkdir(parents=True, mode=0o700)
        return path
    if not path.is_dir():
        raise ConfigError(f"data folder '{path}' is not a folder")
    if not path.stat().st_mode & 0o077:
        return path
    inner = path / PRIVATE_SUBFOLDER
    try:
        inner.mkdir(mode=0o700)
    except FileExistsError:
        pass
    info = inner.lstat()
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o077:
        raise ConfigError(
            f"data folder '{path}' is open to others and '{inner}' is not a private folder "
            "of this user (mode 0700); remove it or choose another --data-dir"
        )
    return inner


def load_or_create_keys(path: Path) -> tuple[str, str]:
    """Read the robot and admin keys from ``path``, creating random ones if absent.

    The file is written with owner-only permissions (0600), atomically, from a
    fresh temporary file (a leftover one with other permissions is not reused).

    Raises
    ------
    ConfigError
        If the file exists but is not a JSON object with both keys.
    """
    if path.exists():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            keys = str(data["robot_key"]), str(data["admin_key"])
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            raise ConfigError(
                f"key file '{path}' is not valid (expected JSON with robot_key and admin_key); "
                "fix or delete it to create new keys"
            ) from exc
        if path.stat().st_mode & 0o077 and path.stat().st_uid == os.getuid():
            os.chmod(path, 0o600)  # written by an older sayhi with a looser mode
        return keys
    keys = {"robot_key": secrets.token_urlsafe(24), "admin_key": secrets.token_urlsafe(24)}
    if not path.parent.exists():
        path.parent.mkdir(parents=True, mode=0o700)
    _write_private_json(path, keys)
    return keys["robot_key"], keys["admin_key"]


def _write_private_json(path: Path, data: dict) -> None:
    """Replace ``path`` atomically by ``data`` as JSON, mode 0600, from a fresh temporary file."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(data, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
    _write_private_json(path, data)
    return data["viewer_key"]
