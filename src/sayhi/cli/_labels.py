"""Label commands: ``sayhi labels import``, ``apply``, ``export``, ``from-audio``."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import typer
from rich.console import Console

from sayhi.cli._app import app

labels_app = typer.Typer(
    help=(
        "Labels from annotation tools (ELAN .eaf, Label Studio JSON/JSON-MIN, BORIS aggregated "
        "events, CSV start_s,end_s,label): import them as per-frame labels at 10 fps, label an "
        "extracted dataset, export labels or predictions to ELAN for review."
    ),
    no_args_is_help=True,
)
app.add_typer(labels_app, name="labels")

console = Console(stderr=True)
out_console = Console(soft_wrap=True)  # one line a recording, paths unbroken

_MAP_HELP = (
    "Label mapping: a YAML/JSON file ({tool: ours} or {labels: {...}, opener: {...}}) or a "
    "TOOL_LABEL=wait|speak|listen pair; repeat it. wait/speak/listen map to themselves."
)
_TIER_HELP = (
    "ELAN tier, or Label Studio TimelineLabels control name (needed when there are several)."
)
_GAPS_HELP = (
    "Frames no segment covers: 'wait' labels them wait, 'drop' leaves them out (import: no row; "
    "apply: the frame is removed from the interaction)."
)


_MEDIA_OFFSET_HELP = (
    "BORIS: NAME=SECONDS, the observation time at which media file NAME starts (the length of"
    " the files played before it); repeat it. A later media file without one is refused."
)


def _media_offsets(pairs: list[str]) -> dict[str, float]:
    from sayhi.errors import ConfigError

    out = {}
    for pair in pairs:
        name, sep, value = pair.rpartition("=")
        try:
            out[name] = float(value)
        except ValueError:
            name = ""
        if not sep or not name:
            raise ConfigError(f"--media-offset must be NAME=SECONDS, got {pair!r}")
    return out


def _read_options(fmt, tier, frame_rate, media, subject, offset, media_offsets=()):
    from sayhi.data.annotations import ReadOptions

    return ReadOptions(
        format=fmt, tier=tier, frame_rate=frame_rate, media=media, subject=subject,
        offset_s=offset, media_offsets=_media_offsets(list(media_offsets)),
    )  # fmt: skip


def _show_problems(problems, limit: int = 10) -> None:
    if not problems:
        return
    counts = Counter(p.kind for p in problems)
    summary = ", ".join(f"{n} {kind}" for kind, n in counts.items())
    console.print(f"[yellow]{len(problems)} problem(s) reported[/]: {summary}")
    shown = 0
    for kind in counts:
        for p in [p for p in problems if p.kind == kind][: max(1, limit // len(counts))]:
            console.print(f"  [yellow]{kind}[/] {p}", highlight=False, soft_wrap=True)
            shown += 1
    if shown < len(problems):
        console.print(f"  ... and {len(problems) - shown} more (--all-problems lists them all)")


def _maybe_all(problems, show_all: bool) -> None:
    _show_problems(problems, limit=len(problems) if show_all else 10)


@labels_app.command("import")
def import_(
    file: Path = typer.Argument(..., help="Annotation file."),
    out: Path = typer.Option(
        ..., "--out", "-o", help="Per-frame label CSV to write (frame,timestamp_s,label)."
    ),
    fmt: str = typer.Option("auto", "--format", help="auto|elan|labelstudio|boris|csv."),
    tier: str = typer.Option(None, "--tier", help=_TIER_HELP),
    mapping: list[str] = typer.Option([], "--map", help=_MAP_HELP),
    duration: float = typer.Option(
        None,
        "--duration",
        help="Video duration in seconds (frames run to it; later segments are reported).",
    ),
    gaps: str = typer.Option("wait", "--gaps", help=_GAPS_HELP),
    frame_rate: float = typer.Option(
        None,
        "--frame-rate",
        help="Label Studio: frameRate of the labelling config (ranges are frame numbers).",
    ),
    media: str = typer.Option(
        None,
        "--media",
        help="The video to take from a file covering several"
        " (BORIS media file, Label Studio task video).",
    ),
    subject: str = typer.Option(
        None, "--subject", help="BORIS: the subject to take when several were coded."
    ),
    offset: float = typer.Option(
        0.0,
        "--offset",
        help="Seconds to subtract from every time"
        " (e.g. a BORIS observation's earlier media files).",
    ),
    media_offset: list[str] = typer.Option([], "--media-offset", help=_MEDIA_OFFSET_HELP),
    start: float = typer.Option(
        None, "--start", help="Trim (as `sayhi extract --start`): first second of video time kept."
    ),
    end: float = typer.Option(None, "--end", help="Trim: last second of video time kept."),
    all_problems: bool = typer.Option(
        False, "--all-problems", help="List every problem, not the first ten."
    ),
) -> None:
    """Turn one annotation file into per-frame labels at 10 fps.

    A frame at t = i/10 s takes the label of the segment with start <= t < end
    (the later-starting segment wins where segments overlap). Overlaps, gaps,
    unmapped labels and segments past --duration are reported with file and
    time; a file that does not parse is an error. With --start/--end the
    frames are those of `sayhi extract --start/--end` (frame 0 at --start);
    timestamp_s stays video time, the annotation's time.
    """
    from sayhi.data.annotations import (
        LabelOptions,
        label_frames,
        parse_map_options,
        read_annotation,
        trimmed_frame_times,
        write_labels_csv,
    )

    label_map = parse_map_options(mapping)
    options = LabelOptions(gaps=gaps, duration_s=duration)
    read = _read_options(fmt, tier, frame_rate, media, subject, offset, media_offset)
    ann = read_annotation(file, read)
    times = None
    if start is not None or end is not None:
        times = trimmed_frame_times(ann, start, end if end is not None else duration)
    labels = label_frames(ann, label_map, options, timestamps=times)
    _maybe_all(labels.problems, all_problems)
    write_labels_csv(out, labels)
    counts = Counter(labels.labels.tolist())
    shown = ", ".join(f"{k} {counts[k]}" for k in ("wait", "listen", "speak") if counts[k])
    out_console.print(f"{len(labels)} frames ({shown}) -> {out}")


@labels_app.command("apply")
def apply(
    dataset: Path = typer.Argument(..., help="Extracted dataset folder (labelled in place)."),
    annotations: list[Path] = typer.Option(
        ...,
        "--annotations",
        "-a",
        help="Annotation file or folder; repeat it. A file's stem (or the video it names)"
        " is the interaction id.",
    ),
    fmt: str = typer.Option("auto", "--format", help="auto|elan|labelstudio|boris|csv."),
    tier: str = typer.Option(None, "--tier", help=_TIER_HELP),
    mapping: list[str] = typer.Option([], "--map", help=_MAP_HELP),
    gaps: str = typer.Option("wait", "--gaps", help=_GAPS_HELP),
    frame_rate: float = typer.Option(
        None, "--frame-rate", help="Label Studio: frameRate of the labelling config."
    ),
    subject: str = typer.Option(
        None, "--subject", help="BORIS: the subject to take when several were coded."
    ),
    offset: float = typer.Option(0.0, "--offset", help="Seconds to subtract from every time."),
    media_offset: list[str] = typer.Option([], "--media-offset", help=_MEDIA_OFFSET_HELP),
    all_problems: bool = typer.Option(False, "--all-problems", help="List every problem."),
) -> None:
    """Fill the label column of an extracted dataset from annotation files.

    Each annotation is matched to the interaction whose id is the stem of the
    file (or of the video the file names); each labelled interaction is
    rewritten atomically. Annotation time is video time: an interaction
    extracted with --start is labelled from its start offset on. An annotation
    that fails or names no interaction of the dataset is reported and skipped;
    the command then exits non-zero after labelling the others. A mapping's
    'opener' part sets the manifest's opener.
    """
    from rich.progress import Progress

    from sayhi.data.annotations import apply_annotations, find_annotation_files, parse_map_options
    from sayhi.errors import AnnotationError

    label_map = parse_map_options(mapping)
    read_options = _read_options(fmt, tier, frame_rate, None, subject, offset, media_offset)
    files = find_annotation_files(annotations)
    if not files:
        raise AnnotationError(f"no annotation files in {[str(a) for a in annotations]}")
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("reading annotations", total=len(files))
        report = apply_annotations(
            dataset,
            files,
            label_map,
            read_options,
            gaps,
            progress=lambda p: bar.update(task, advance=1, description=p.name),
        )
    _maybe_all(report.problems, all_problems)
    for line in report.failures:
        console.print(f"[red]failed[/] {line}", highlight=False, soft_wrap=True)
    out_console.print(
        f"labelled {len(report.labelled)} interaction(s) in {dataset}"
        + (f"; {len(report.unlabelled)} left as they were" if report.unlabelled else "")
    )
    if report.failures or report.unmatched:
        raise AnnotationError(
            f"{len(report.failures) + len(report.unmatched)} annotation(s) could not be used"
            " (listed above); the other interactions were labelled"
        )


@labels_app.command("export")
def export(
    source: Path = typer.Argument(
        ..., help="Label/prediction table (.csv, .parquet) or dataset folder."
    ),
    out: Path = typer.Option(
        ..., "--out", "-o", help="The .eaf to write (a folder for a whole dataset)."
    ),
    column: list[str] = typer.Option(
        ["label"],
        "--column",
        "-c",
        help="Label column(s) of a table, one ELAN tier each (e.g. -c label -c prediction).",
    ),
    media: Path = typer.Option(
        None, "--media", help="Video to link, so ELAN opens it with the labels."
    ),
    interaction: str = typer.Option(
        None, "--interaction", help="Only this interaction of a dataset."
    ),
) -> None:
    """Write per-frame labels or predictions to ELAN (.eaf) for review.

    Runs of one label become one annotation; frame i covers [i/10, (i+1)/10)
    s, times in ms. Importing the result again gives the same frame labels.
    """
    from sayhi.data.annotations import export_eaf

    written = export_eaf(source, out, columns=column, media=media, interaction=interaction)
    for path in written:
        out_console.print(f"-> {path}")


@labels_app.command("from-audio")
def from_audio(
    videos: list[Path] = typer.Argument(
        ...,
        help="Recordings with sound (any container FFmpeg reads): session recordings "
        "(camera-0.mp4 / audio.m4a in a session folder of sayhi run) or any video.",
    ),  # fmt: skip
    out: Path = typer.Option(..., "--out", "-o", help="Folder for the .eaf files (made if new)."),
    lead: float = typer.Option(
        2.0, help="Seconds before the opening labelled listen (the visitor opens) or speak."
    ),  # fmt: skip
) -> None:
    """Propose labels from the audio, one ELAN .eaf per recording, for a person to check.

    Silero VAD finds the visitor's first speech onset (outside the robot's own
    speech, which a session folder's log gives); the opener is the visitor
    when their voice comes first, else the robot. The last --lead seconds
    before the opening are listen/speak, the rest wait. A session recording's
    file is named for its interaction (session-<id>.eaf, as `sayhi dataset
    from-sessions` names it), any other for the video's stem, so that
    `sayhi labels apply` finds the interaction.
    """
    from rich.progress import Progress

    from sayhi.data.annotations import propose_labels, write_eaf
    from sayhi.errors import AnnotationError
    from sayhi.runtime import SileroVad, speech_onsets
    from sayhi.runtime.audio import AudioError, read_audio

    if lead < 0:
        raise AnnotationError(f"--lead must be 0 or more seconds, got {lead}")
    missing = [str(v) for v in videos if not v.is_file()]
    if missing:
        raise AnnotationError(f"no such recording(s): {missing}")
    vad = SileroVad()
    out.mkdir(parents=True, exist_ok=True)
    failed = 0
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("finding speech", total=len(videos))
        for video in videos:
            bar.update(task, description=video.name)
            try:
                samples = read_audio(video)
            except AudioError as exc:
                console.print(f"[red]failed[/] {exc}", highlight=False, soft_wrap=True)
                failed += 1
                continue
            robot = _robot_speech(video.parent)
            masked = lambda t, robot=robot: any(a <= t <= b for a, b in robot)  # noqa: E731
            proposal = propose_labels(speech_onsets(samples, vad, masked=masked), robot,
                                      lead_s=lead)  # fmt: skip
            name = _interaction_name(video)
            path = write_eaf(out / f"{name}.eaf", {"label": list(proposal.segments)}, media=video)
            opened = f"{proposal.opener} opens at {proposal.opening_s:.2f} s" \
                if proposal.opener else "nobody speaks"  # fmt: skip
            out_console.print(f"{video}: {opened} -> {path}", highlight=False)
            bar.update(task, advance=1)
    if failed:
        raise AnnotationError(f"{failed} recording(s) could not be read (listed above)")


def _interaction_name(video: Path) -> str:
    """``session-<id>`` for a file in a session folder of ``sayhi run``, else the stem."""
    if (video.parent / "session.jsonl").is_file():
        return f"session-{video.parent.name}"
    return video.stem


def _robot_speech(folder: Path) -> list[tuple[float, float]]:
    """The robot's speech spans (session seconds) from a session folder's log, if any.

    A robot ``utterance`` is logged when its say is over, with ``t`` when it
    began: its end is the time of the record logged before it.
    """
    import json

    log = folder / "session.jsonl"
    if not log.is_file():
        return []
    spans, last_t = [], 0.0
    for raw in log.read_text(encoding="utf-8").splitlines():
        try:
            line = json.loads(raw)
        except json.JSONDecodeError:
            continue  # a line being written
        data = line.get("data", {})
        if line.get("type") == "utterance" and data.get("speaker") == "robot":
            spans.append((float(data["t"]), max(float(data["t"]), last_t)))
        elif isinstance(data.get("t"), int | float):
            last_t = float(data["t"])
    return spans
