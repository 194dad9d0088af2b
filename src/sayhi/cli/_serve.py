"""``sayhi serve``: run the back-end service (FastAPI under uvicorn).

Every default comes from :class:`sayhi.server.ServerConfig` and
:class:`sayhi.server.OllamaOptions` (imported without FastAPI: the package
loads lazily), so the CLI and the library cannot drift apart.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from sayhi.cli._app import app
from sayhi.server import OllamaOptions, ServerConfig

console = Console(stderr=True)
_D = ServerConfig.default
_LLM = OllamaOptions()


@app.command("serve")
def serve(
    host: str = typer.Option("127.0.0.1", help="Address to listen on (0.0.0.0 for all)."),
    port: int = typer.Option(8000, min=1, max=65535, help="TCP port."),
    database_url: str = typer.Option(
        None,
        envvar="SAYHI_DATABASE_URL",
        help="SQLAlchemy URL, e.g. postgresql+psycopg://user:pw@host/db. "
        "Default: SQLite (WAL) file sayhi.db in --data-dir.",
    ),
    data_dir: Path = typer.Option(
        None,
        envvar="SAYHI_DATA_DIR",
        help="Folder for the default SQLite database and generated keys (default: "
        "$XDG_DATA_HOME/sayhi or ~/.local/share/sayhi). A folder the server creates is "
        "0700; an existing one keeps its mode, and if others can read or write it the files "
        "go into a private sayhi-private/ inside it (docs/server.md).",
    ),
    robot_key: str = typer.Option(
        None, envvar="SAYHI_ROBOT_KEY", help="Robot API key (default: generated, in keys.json)."
    ),
    admin_key: str = typer.Option(
        None, envvar="SAYHI_ADMIN_KEY", help="Admin API key (default: generated, in keys.json)."
    ),
    viewer_key: str = typer.Option(
        None,
        envvar="SAYHI_VIEWER_KEY",
        help="Read-only key of the live view /view (default: generated, in keys.json).",
    ),
    knowledge_base: Path = typer.Option(
        None, "--kb", envvar="SAYHI_KB", help="Knowledge-base YAML (default: shipped starter)."
    ),
    llm_url: str = typer.Option(_LLM.url, envvar="SAYHI_LLM_URL", help="Ollama server address."),
    llm_model: str = typer.Option(_LLM.model, envvar="SAYHI_LLM_MODEL", help="Ollama model name."),
    llm_timeout: float = typer.Option(
        _LLM.timeout_s,
        min=0.1,
        help="Overall deadline of an LLM call in seconds (then the fixed answer).",
    ),
    llm_max_tokens: int = typer.Option(_LLM.max_tokens, min=1, help="Token cap of an LLM answer."),
    llm_max_chars: int = typer.Option(
        _LLM.max_chars, min=1, help="Character cap of an LLM answer."
    ),
    llm_max_concurrent: int = typer.Option(
        _D("llm_max_concurrent"), min=1, help="LLM calls at once; one more is 503 + Retry-After."
    ),
    worker_threads: int = typer.Option(
        _D("worker_threads"), min=1, help="Threads for database work."
    ),
    llm_stream: bool = typer.Option(_LLM.stream, help="Stream the LLM answer (NDJSON)."),
    no_llm: bool = typer.Option(
        False, "--no-llm", help="No LLM: uncovered questions get the fixed answer."
    ),
    prompt: str = typer.Option(
        _D("prompt"),
        envvar="SAYHI_LLM_PROMPT",
        help="LLM system prompt.",
        show_default="the paper's",
    ),
    history_turns: int = typer.Option(
        _D("history_turns"), min=0, help="Earlier utterances the LLM sees."
    ),
    experiment: bool = typer.Option(
        _D("experiment"), help="Assign greet-first / listen-first at random (block randomisation)."
    ),
    seed: int = typer.Option(
        _D("experiment_seed"), min=0, help="Seed of the block randomisation (recorded)."
    ),
    block_size: int = typer.Option(
        _D("block_size"), min=2, help="Block length of the randomisation (even)."
    ),
    retention_days: float = typer.Option(
        _D("retention_days"), help="Purge removes sessions older than this."
    ),
    purge_every: float = typer.Option(
        _D("purge_every_h"),
        min=0,
        help="Hours between automatic purges, the first at start (0: off).",
    ),
    consent_ttl: float = typer.Option(
        _D("consent_ttl_s"), help="Seconds a buzzer press stays valid (the person leaving ends it)."
    ),
    max_body_kib: int = typer.Option(
        _D("max_body_bytes") // 1024, min=1, help="Largest request body in KiB."
    ),
    max_json_depth: int = typer.Option(
        _D("max_json_depth"), min=2, help="Deepest JSON nesting of a request body."
    ),
    body_timeout: float = typer.Option(
        _D("body_timeout_s"), help="Seconds a client has to send a request body (then 408)."
    ),
    header_timeout: float = typer.Option(
        _D("header_timeout_s"),
        help="Seconds a client has to send a request line and headers, from connecting or "
        "from the previous response (then the connection is closed: slowloris).",
    ),
    log_level: str = typer.Option("info", help="uvicorn log level."),
) -> None:
    """Run the back-end: sessions, consent, utterances, dialogue, maintenance.

    With no options it uses a SQLite file and generated API keys in the data
    folder, the shipped museum knowledge base and Ollama on localhost. The API
    is documented at http://HOST:PORT/docs.
    """
    import uvicorn

    from sayhi.server import (
        create_app,
        default_data_dir,
        header_timeout_protocol,
        load_or_create_keys,
        load_or_create_viewer_key,
        private_folder,
        safe_url,
    )

    data_dir = private_folder(data_dir or default_data_dir())
    if database_url is None:
        database_url = f"sqlite:///{(data_dir / 'sayhi.db').resolve()}"
    key_file = data_dir / "keys.json"
    if robot_key is None or admin_key is None:
        stored_robot, stored_admin = load_or_create_keys(key_file)
        robot_key = robot_key or stored_robot
        admin_key = admin_key or stored_admin
        console.print(f"API keys: {key_file.resolve()}")
    if viewer_key is None and key_file.exists():
        viewer_key = load_or_create_viewer_key(key_file)
    llm = None
    if not no_llm:
        llm = OllamaOptions(
            url=llm_url,
            model=llm_model,
            timeout_s=llm_timeout,
            max_tokens=llm_max_tokens,
            max_chars=llm_max_chars,
            stream=llm_stream,
        )
    config = ServerConfig(
        database_url=database_url,
        robot_key=robot_key,
        admin_key=admin_key,
        knowledge_base=knowledge_base,
        llm=llm,
        prompt=prompt,
        history_turns=history_turns,
        llm_max_concurrent=llm_max_concurrent,
        worker_threads=worker_threads,
        experiment=experiment,
        experiment_seed=seed,
        block_size=block_size,
        retention_days=retention_days,
        purge_every_h=purge_every,
        consent_ttl_s=consent_ttl,
        max_body_bytes=max_body_kib * 1024,
        max_json_depth=max_json_depth,
        body_timeout_s=body_timeout,
        header_timeout_s=header_timeout,
        viewer_key=viewer_key,
    )
    application = create_app(config)  # migrates and loads the KB: fails here, not later
    console.print(f"database: {safe_url(database_url)}")
    console.print(f"knowledge base: {application.state.service.dialogue.kb.name}")
    console.print(f"API docs: http://{host}:{port}/docs")
    console.print(f"live view: http://{host}:{port}/view (admin or viewer key)")
    # timeout_graceful_shutdown: open /view pages keep event streams open; Ctrl-C must not wait.
    # http: uvicorn's h11 with a deadline on request headers (uvicorn has none).
    uvicorn.run(application, host=host, port=port, log_level=log_level, access_log=False,
                timeout_graceful_shutdown=5,
                http=header_timeout_protocol(config.header_timeout_s))  # fmt: skip
