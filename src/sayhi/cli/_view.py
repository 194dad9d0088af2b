"""``sayhi view``: the live view in the browser (``sayhi view demo``: watch a replayed visit)."""

from __future__ import annotations

import secrets
import tempfile
import time
from pathlib import Path

import typer
from rich.console import Console

from sayhi.cli._app import app

console = Console(stderr=True)
view_app = typer.Typer(help="The live view in the browser.", no_args_is_help=True)
app.add_typer(view_app, name="view")


@view_app.command("demo")
def demo(
    host: str = typer.Option("127.0.0.1", help="Address to listen on."),
    port: int = typer.Option(8000, min=0, max=65535, help="TCP port (0: any free one)."),
    visits: int = typer.Option(
        3, min=0, help="Visitors to replay (0: one after another, forever)."
    ),
    speed: float = typer.Option(
        1.0, min=0.1, max=100.0, help="Replay speed (1: the loop's 10 fps)."
    ),
    seed: int = typer.Option(0, min=0, help="Seed of the simulated data and the small policy."),
    skeleton: bool = typer.Option(True, help="The station shares the skeleton (pose2d)."),
    data_dir: Path = typer.Option(
        None, help="Folder of the demo's SQLite database (default: a temporary one)."
    ),
    stay: bool = typer.Option(True, help="Keep serving after the visits (Ctrl-C ends)."),
) -> None:
    """Run the back-end with the live view and replay simulated visitors into it.

    A stand-in for ``sayhi run --replay`` + ``sayhi serve``: the visitors are
    simulated, the decisions come from a small random-forest timing policy
    trained on simulated data (seconds), the dialogue is answered by the
    back-end (knowledge base; no LLM, so uncovered questions get the fixed
    answer). Open the printed address and log in with the viewer key.
    """
    import httpx

    from sayhi.server import (
        DemoVisit,
        ServerConfig,
        ViewServer,
        create_app,
        demo_policy,
        replay_visit,
    )

    with tempfile.TemporaryDirectory(prefix="sayhi-view-demo-") as tmp:
        folder = data_dir or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        keys = {name: secrets.token_urlsafe(18) for name in ("robot", "admin", "viewer")}
        config = ServerConfig(
            database_url=f"sqlite:///{(folder / 'view-demo.db').resolve()}",
            robot_key=keys["robot"],
            admin_key=keys["admin"],
            viewer_key=keys["viewer"],
            llm=None,
            purge_every_h=0,
        )
        console.print("training the demo's small policy on simulated data ...")
        policy, interactions = demo_policy(seed)
        with ViewServer(create_app(config), host, port) as server:
            console.print(f"live view: {server.url}")
            console.print(f"viewer key: {keys['viewer']}   (admin key: {keys['admin']})")
            robot = httpx.Client(base_url=server.base, headers={"X-API-Key": keys["robot"]})
            with robot:
                # A second station with someone who has not pressed the buzzer.
                robot.post("/presence", json={"station_id": "bonn-2", "present": True})
                n = 0
                while visits == 0 or n < visits:
                    visitor = interactions[n % len(interactions)]
                    visit = DemoVisit(station_id="bonn-1", speed=speed, skeleton=skeleton)
                    console.print(f"visit {n + 1}: {visitor.interaction_id} "
                                  f"(simulated, {visitor.meta['opener']} opens)")  # fmt: skip
                    sid = replay_visit(robot, visitor, policy, visit)
                    console.print(f"  stored as session {sid}")
                    n += 1
                    time.sleep(2 / speed)
            if stay:
                console.print("visits done; still serving (Ctrl-C ends)")
                try:
                    while True:
                        time.sleep(1)
                except KeyboardInterrupt:
                    pass
