"""``sayhi serve``: run the back-end service (FastAPI under uvicorn).

Every option is a field, declared once with its default and help:
:class:`ServeOptions` here (where to listen, the database, the keys), and
:class:`sayhi.server.ServerConfig` and :class:`sayhi.server.OllamaOptions`
(imported without FastAPI: the package loads lazily), so the CLI and the
library cannot drift apart. Each option is also read from ``SAYHI_<FLAG>``
(``SAYHI_PORT``, ``SAYHI_DATABASE_URL``, ...); a flag given wins.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rich.console import Console

from sayhi._option import option
from sayhi.cli._app import app
from sayhi.cli._options import Parsed, with_options
from sayhi.server import OllamaOptions, ServerConfig

console = Console(stderr=True)

_KEY_FILE_HELP = ("A file holding the {} key (a container secret, say; its first line); "
                  "--{}-key wins.")  # fmt: skip


@dataclass(frozen=True)
class ServeOptions:
    """The options of ``sayhi serve`` that are not the app's configuration."""

    host: str = option("127.0.0.1", "Address to listen on (0.0.0.0 for all).")
    port: int = option(8000, "TCP port.", min=1, max=65535)
    database_url: str | None = option(
        None, "SQLAlchemy URL, e.g. postgresql+psycopg://user:pw@host/db. "
        "Default: SQLite (WAL) file sayhi.db in --data-dir.")  # fmt: skip
    data_dir: Path | None = option(
        None, "Folder for the default SQLite database and generated keys (default: "
        "$XDG_DATA_HOME/sayhi or ~/.local/share/sayhi). A folder the server creates is "
        "0700; an existing one keeps its mode, and if others can read or write it the files "
        "go into a private sayhi-private/ inside it (docs/server.md).")  # fmt: skip
    robot_key: str | None = option(
        None, "Robot API key (default: generated, in keys.json).", repr=False
    )
    admin_key: str | None = option(
        None, "Admin API key (default: generated, in keys.json).", repr=False
    )
    viewer_key: str | None = option(
        None, "Read-only key of the live view /view (default: generated, in keys.json).",
        repr=False)  # fmt: skip
    robot_key_file: Path | None = option(None, _KEY_FILE_HELP.format("robot", "robot"))
    admin_key_file: Path | None = option(None, _KEY_FILE_HELP.format("admin", "admin"))
    viewer_key_file: Path | None = option(None, _KEY_FILE_HELP.format("viewer", "viewer"))
    no_llm: bool = option(False, "No LLM: uncovered questions get the fixed answer.",
                          flag="--no-llm")  # fmt: skip
    log_level: str = option("info", "uvicorn log level.")


def _read_key(path: Path, role: str) -> str:
    from sayhi.errors import ConfigError

    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"--{role}-key-file '{path}' cannot be read ({exc.__class__.__name__})"
                          ) from exc  # fmt: skip
    if not lines or not lines[0].strip():
        raise ConfigError(f"--{role}-key-file '{path}' is empty (the key is its first line)")
    return lines[0].strip()


def _keys(o: ServeOptions, data_dir: Path) -> dict[str, str | None]:
    """``{role}_key`` of each role: given, from its key file, or from keys.json (generated)."""
    from sayhi.server import load_or_create_keys, load_or_create_viewer_key

    keys = {}
    for role in ("robot", "admin", "viewer"):
        given, path = getattr(o, f"{role}_key"), getattr(o, f"{role}_key_file")
        keys[f"{role}_key"] = given if given is not None or path is None else _read_key(path, role)
    key_file = data_dir / "keys.json"
    if keys["robot_key"] is None or keys["admin_key"] is None:
        stored = dict(zip(("robot_key", "admin_key"), load_or_create_keys(key_file), strict=True))
        keys = {k: v or stored.get(k) for k, v in keys.items()}
        console.print(f"API keys: {key_file.resolve()}")
    if keys["viewer_key"] is None and key_file.exists():
        keys["viewer_key"] = load_or_create_viewer_key(key_file)
    return keys


@app.command("serve")
@with_options(ServeOptions, ServerConfig, OllamaOptions, env_prefix="SAYHI_")
def serve(args: Parsed) -> None:
    """Run the back-end: sessions, consent, utterances, dialogue, maintenance.

    With no options it uses a SQLite file and generated API keys in the data
    folder, the shipped museum knowledge base and Ollama on localhost. The API
    is documented at http://HOST:PORT/docs. Every option is also read from
    the environment variable shown (a flag given wins).
    """
    import uvicorn

    from sayhi.server import (
        create_app,
        default_data_dir,
        header_timeout_protocol,
        private_folder,
        safe_url,
    )

    o = args.build(ServeOptions)
    data_dir = private_folder(o.data_dir or default_data_dir())
    database_url = o.database_url or f"sqlite:///{(data_dir / 'sayhi.db').resolve()}"
    llm = None if o.no_llm else args.build(OllamaOptions)
    config = args.build(ServerConfig, database_url=database_url, llm=llm, **_keys(o, data_dir))
    application = create_app(config)  # migrates and loads the KB: fails here, not later
    console.print(f"database: {safe_url(database_url)}")
    console.print(f"knowledge base: {application.state.service.dialogue.kb.name}")
    console.print(f"recordings: {config.media_folder()}")
    console.print(f"API docs: http://{o.host}:{o.port}/docs")
    console.print(f"live view: http://{o.host}:{o.port}/view (admin or viewer key)")
    # timeout_graceful_shutdown: open /view pages keep event streams open; Ctrl-C must not wait.
    # http: uvicorn's h11 with a deadline on request headers (uvicorn has none).
    uvicorn.run(application, host=o.host, port=o.port, log_level=o.log_level, access_log=False,
                timeout_graceful_shutdown=5,
                http=header_timeout_protocol(config.header_timeout_s))  # fmt: skip
