"""Annotation files in and out, and labelling a dataset: the I/O of annotations.

Reading opens the file with the tool's own library or format (pympi for ELAN,
``json`` for Label Studio, pandas for BORIS and CSV tables) and hands the
parsed data to the pure interpreters in ``_formats``; everything written goes
to a temporary file that is renamed into place.
"""

from __future__ import annotations

import io as _io
import json
import mimetypes
import os
import unicodedata
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from sayhi._atomic import atomic_write_bytes
from sayhi.data._format import MIN_FRAMES
from sayhi.data._interaction import Interaction
from sayhi.data._source import interaction_id_from_name, parse_source
from sayhi.data.annotations._formats import (
    boris_annotations,
    csv_annotations,
    elan_annotations,
    labelstudio_annotations,
    media_stem,
)
from sayhi.data.annotations._frames import FrameLabels, label_frames, labels_to_segments
from sayhi.data.annotations._model import (
    Annotation,
    LabelMap,
    LabelOptions,
    Problem,
    ReadOptions,
    Segment,
)
from sayhi.data.io import INFO_FILE, Dataset, DatasetWriter, open_dataset
from sayhi.errors import AnnotationError, ConfigError, SayhiError
from sayhi.schema import FPS

__all__ = [
    "ANNOTATION_SUFFIXES",
    "detect_format",
    "read_annotations",
    "read_annotation",
    "read_label_map",
    "parse_map_options",
    "write_labels_csv",
    "write_eaf",
    "export_eaf",
    "ApplyReport",
    "apply_annotations",
    "find_annotation_files",
]

#: File suffixes looked at when a folder of annotations is given.
ANNOTATION_SUFFIXES = (".eaf", ".json", ".tsv", ".csv", ".txt")


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise AnnotationError(f"{path}: annotation file does not exist") from exc
    except OSError as exc:
        raise AnnotationError(f"{path}: cannot be read ({exc.strerror})") from exc
    if not data.strip():
        raise AnnotationError(f"{path}: annotation file is empty")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise AnnotationError(
            f"{path}: is not a text annotation file (not UTF-8 at byte {exc.start})"
        ) from exc


def detect_format(path: str | os.PathLike, text: str | None = None) -> str:
    """Which tool wrote a file, from its name and first line.

    Raises
    ------
    AnnotationError
        If it cannot tell.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".eaf":
        return "elan"
    if suffix == ".json":
        return "labelstudio"
    text = _read_text(path) if text is None else text
    head = text.lstrip()[:1]
    if head == "<" and "ANNOTATION_DOCUMENT" in text[:2000]:
        return "elan"
    if head in ("[", "{"):
        return "labelstudio"
    first = text.splitlines()[0] if text else ""
    if "Start (s)" in first and "Behavior" in first:
        return "boris"
    if "start_s" in first and "end_s" in first:
        return "csv"
    raise AnnotationError(
        f"{path}: cannot tell which tool wrote it; pass --format elan|labelstudio|boris|csv"
    )


def _read_table(text: str, path: Path) -> pd.DataFrame:
    first = text.splitlines()[0]
    sep = "\t" if "\t" in first else ("," if "," in first else ";")
    try:
        # strings throughout: BORIS writes "NA" durations and empty modifiers
        return pd.read_csv(
            _io.StringIO(text), sep=sep, dtype=str, keep_default_na=False, skipinitialspace=True
        )
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as exc:
        raise AnnotationError(f"{path}: is not a readable table ({exc})") from exc


def read_annotations(
    path: str | os.PathLike, options: ReadOptions | None = None
) -> list[Annotation]:
    """Read the segments of an annotation file, one Annotation per video in it.

    Parameters
    ----------
    path : path of an ELAN ``.eaf``, a Label Studio JSON/JSON-MIN export, a
        BORIS aggregated-events TSV/CSV, or a ``start_s,end_s,label`` CSV
    options : ReadOptions, optional

    Raises
    ------
    AnnotationError
        If the file is missing, empty, does not parse, or lacks what its
        format needs (tier, columns, frame rate), naming the file.
    """
    options = options or ReadOptions()
    path = Path(path)
    file = str(path)
    text = _read_text(path)
    fmt = options.format if options.format != "auto" else detect_format(path, text)
    if fmt == "elan":
        import pympi  # imported here: only ELAN files need it

        _refuse_xml_declarations(path)
        try:
            eaf = pympi.Elan.Eaf(str(path))
        except Exception as exc:  # pympi raises bare Exceptions and XML errors alike
            raise AnnotationError(f"{file}: is not a readable ELAN .eaf file ({exc})") from exc
        return elan_annotations(eaf, file, options)
    if fmt == "labelstudio":
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise AnnotationError(
                f"{file}: is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
            ) from exc
        return labelstudio_annotations(obj, file, options)
    table = _read_table(text, path)
    if fmt == "boris":
        return boris_annotations(table, file, options)
    return csv_annotations(table, file, options)


def _refuse_xml_declarations(path: Path) -> None:
    """Refuse an XML file with a DTD or entity declarations before any parser expands them.

    ELAN writes neither (it uses an XML schema); a DTD in an ``.eaf`` can only
    be an entity-expansion bomb or an external-entity reference.
    """
    import defusedxml
    import defusedxml.ElementTree as SafeET

    try:
        SafeET.parse(str(path), forbid_dtd=True)
    except defusedxml.DefusedXmlException as exc:
        raise AnnotationError(
            f"{path}: declares a DTD or XML entities, which ELAN files never do; refused "
            f"(entity expansion) ({type(exc).__name__})"
        ) from exc
    except SafeET.ParseError:
        pass  # not well-formed: pympi reports it in its own words


def read_annotation(path: str | os.PathLike, options: ReadOptions | None = None) -> Annotation:
    """Read an annotation file that must hold exactly one video's segments.

    Raises
    ------
    AnnotationError
        As :func:`read_annotations`, and if the file covers several videos
        (choose one with ``ReadOptions.media``).
    """
    found = read_annotations(path, options)
    if len(found) > 1:
        names = [a.media or "?" for a in found]
        raise AnnotationError(
            f"{path}: holds annotations of {len(found)} videos {names}; choose one with --media"
        )
    return found[0]


def read_label_map(path: str | os.PathLike) -> LabelMap:
    """Read a label mapping file (YAML or JSON).

    Raises
    ------
    ConfigError
        If it does not exist, does not parse, or maps to non-sayhi labels.
    """
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"label mapping '{path}' cannot be read ({exc})") from exc
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        detail = str(exc).splitlines()[0]
        raise ConfigError(f"label mapping '{path}' does not parse ({detail})") from exc
    return LabelMap.from_dict(data, f"label mapping '{path}'")


def parse_map_options(values: Iterable[str]) -> LabelMap:
    """The ``--map`` options: each a mapping file, or a ``tool=ours`` pair.

    Later options win over earlier ones.
    """
    out = LabelMap()
    for value in values:
        if Path(value).is_file():
            out = out.merged(read_label_map(value))
        elif "=" in value:
            out = out.merged(LabelMap.from_pairs([value]))
        else:
            raise ConfigError(
                f"--map {value!r} is neither a mapping file nor a TOOL_LABEL=wait|speak|listen pair"
            )
    return out


def write_labels_csv(path: str | os.PathLike, labels: FrameLabels) -> Path:
    """Write per-frame labels as ``frame,timestamp_s,label``, atomically."""
    path = Path(path)
    table = pd.DataFrame(
        {
            "frame": labels.frames,
            "timestamp_s": np.round(labels.timestamps, 6),
            "label": labels.labels,
        }
    )
    atomic_write_bytes(path, table.to_csv(index=False).encode())
    return path


def write_eaf(
    path: str | os.PathLike,
    tiers: Mapping[str, Sequence[Segment]],
    *,
    media: str | os.PathLike | None = None,
) -> Path:
    """Write segments to an ELAN ``.eaf`` file (one tier each), atomically.

    Parameters
    ----------
    path : the ``.eaf`` to write
    tiers : tier name -> segments (times in seconds; written in ms)
    media : the video, linked so ELAN opens it with the annotation (optional)
    """
    import pympi

    path = Path(path)
    eaf = pympi.Elan.Eaf(author="sayhi")
    eaf.remove_tier("default")
    for name, segments in tiers.items():
        eaf.add_tier(name)
        for seg in segments:
            start, end = round(seg.start_s * 1000), round(seg.end_s * 1000)
            if end > start:
                eaf.add_annotation(name, start, end, seg.label)
    if media is not None:
        media = Path(media)
        mime = mimetypes.guess_type(media.name)[0] or "video/mp4"
        rel = os.path.relpath(media.resolve(), path.resolve().parent)
        eaf.add_linked_file(media.resolve().as_uri(), relpath=rel, mimetype=mime)
    doc = pympi.Elan.to_adocument(eaf, True)
    atomic_write_bytes(path, ET.tostring(doc, encoding="UTF-8", xml_declaration=True))
    return path


def _table_segments(table: pd.DataFrame, columns: Sequence[str], where: str) -> dict:
    if "timestamp_s" in table.columns:
        times = pd.to_numeric(table["timestamp_s"], errors="coerce").to_numpy(dtype=np.float64)
    elif "frame" in table.columns:
        times = pd.to_numeric(table["frame"], errors="coerce").to_numpy(dtype=np.float64) / FPS
    else:
        raise AnnotationError(f"{where}: needs a timestamp_s or frame column")
    if np.isnan(times).any() or (len(times) > 1 and not np.all(np.diff(times) > 0)):
        raise AnnotationError(f"{where}: timestamps must be numbers, strictly increasing")
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise AnnotationError(f"{where}: no column(s) {missing}; it has {list(table.columns)[:8]}")
    return {c: labels_to_segments(table[c].tolist(), times) for c in columns}


def export_eaf(
    source: str | os.PathLike,
    out: str | os.PathLike,
    *,
    columns: Sequence[str] = ("label",),
    media: str | os.PathLike | None = None,
    interaction: str | None = None,
) -> list[Path]:
    """Export per-frame labels or predictions to ``.eaf`` for review in ELAN.

    Parameters
    ----------
    source : a table (``.csv`` with ``frame``/``timestamp_s`` and label
        columns, or an interaction ``.parquet``), or a dataset folder
    out : the ``.eaf`` for a table or one interaction; a folder for a dataset
        (one ``<interaction id>.eaf`` each)
    columns : the label columns, one tier each (tables only)
    media : the video to link (a table or one interaction)
    interaction : export only this interaction of a dataset

    Returns
    -------
    list of Path: the files written.
    """
    source, out = Path(source), Path(out)
    if (source / INFO_FILE).is_file():
        ds = open_dataset(source, require_labels=False)
        ids = [interaction] if interaction is not None else ds.ids
        written = []
        for iid in ids:
            inter = ds.interaction(iid)
            target = out if interaction is not None else out / f"{iid}.eaf"
            link = media if interaction is not None else _source_video(inter.meta.get("source"))
            segs = labels_to_segments(inter.labels, inter.timestamps)
            written.append(write_eaf(target, {"label": segs}, media=link))
        return written
    if not source.is_file():
        raise AnnotationError(f"{source}: no such table or dataset folder")
    if source.suffix.lower() == ".parquet":
        from sayhi.data.io import read_table

        try:
            table = read_table(source)
        except SayhiError as exc:
            raise AnnotationError(str(exc)) from exc
    else:
        try:
            table = pd.read_csv(source, dtype={c: "string" for c in columns})
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise AnnotationError(f"{source}: is not a readable CSV table ({exc})") from exc
    return [write_eaf(out, _table_segments(table, columns, str(source)), media=media)]


def _source_video(source) -> Path | None:
    if isinstance(source, str) and source.lower().endswith(
        (".mp4", ".mov", ".avi", ".mkv", ".webm")
    ):
        return Path(source)
    return None


# labelling a dataset -------------------------------------------------------------------


@dataclass
class ApplyReport:
    """What :func:`apply_annotations` did.

    Attributes
    ----------
    labelled : dict of interaction id -> FrameLabels written
    problems : list of Problem (reported, handled)
    failures : list of str, one line per annotation that could not be used
    unlabelled : interaction ids no annotation matched (left as they were)
    """

    @property
    def unmatched(self) -> list[Problem]:
        """Annotations that name no interaction of the dataset (not used)."""
        return [p for p in self.problems if p.kind == "unmatched"]

    labelled: dict[str, FrameLabels] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    unlabelled: list[str] = field(default_factory=list)


def find_annotation_files(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """The annotation files among paths: files as given, folders searched recursively."""
    files = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(
                f
                for f in p.rglob("*")
                if f.is_file()
                and f.suffix.lower() in ANNOTATION_SUFFIXES
                and not f.name.startswith(".")
            )
        else:
            files.append(p)
    return files


def apply_annotations(
    dataset: str | os.PathLike,
    annotations: Iterable[str | os.PathLike],
    label_map: LabelMap,
    read_options: ReadOptions | None = None,
    gaps: str = "wait",
    *,
    progress: Callable[[Path], None] | None = None,
) -> ApplyReport:
    """Fill the ``label`` column of an extracted dataset from annotation files.

    An annotation belongs to the interaction whose id is the stem of the
    video it names (ELAN linked media, BORIS media file, Label Studio task
    video) or, when the file holds one video, the stem of the file itself.
    Every annotation is turned into labels first; then each labelled
    interaction is rewritten atomically through :class:`DatasetWriter`. An
    annotation that fails is reported in ``failures`` and the others go on.
    With ``gaps="drop"`` unlabelled frames are removed from the interaction
    (``timestamp_s`` keeps their times in the video; ``utterance_s`` is moved
    by the frames dropped at the start).

    Raises
    ------
    DatasetError
        If the dataset cannot be opened.
    """
    read_options = read_options or ReadOptions()
    options = LabelOptions(gaps=gaps)
    ds = open_dataset(dataset, require_labels=False)
    ids = set(ds.ids)
    report = ApplyReport()
    matched = _match_annotations(annotations, ids, read_options, report, progress)
    updates = _label_matched(ds, matched, label_map, options, report)
    writer = DatasetWriter(ds.root, ds.info)
    for inter in updates:
        writer.add(inter, require_labels=True)
    report.unlabelled = [i for i in ds.ids if i not in report.labelled]
    return report


def _match_annotations(
    annotations: Iterable[str | os.PathLike],
    ids: set[str],
    read_options: ReadOptions,
    report: ApplyReport,
    progress: Callable[[Path], None] | None,
) -> dict[str, Annotation]:
    """Read every annotation file and match each annotation to an interaction id.

    Files that cannot be read and interactions annotated twice go to
    ``report.failures``, annotations of no interaction in the dataset to
    ``report.problems``.
    """
    matched: dict[str, Annotation] = {}
    for path in find_annotation_files(annotations):
        if progress is not None:
            progress(path)
        try:
            found = read_annotations(path, read_options)
        except AnnotationError as exc:
            report.failures.append(str(exc))
            continue
        for ann in found:
            candidates = _candidate_ids(ann.media, path, len(found))
            iid = next((c for c in candidates if c in ids), None)
            if iid is None:
                report.problems.append(
                    Problem(
                        "unmatched",
                        ann.file,
                        None,
                        None,
                        f"no interaction {' or '.join(repr(c) for c in candidates if c)} in"
                        f" the dataset; annotation not used",
                    )
                )
            elif iid in matched:
                report.failures.append(
                    f"{ann.file}: interaction {iid!r} is annotated twice (also by"
                    f" {matched[iid].file}); remove one"
                )
            else:
                matched[iid] = ann
    return matched


def _label_matched(
    ds: Dataset,
    matched: dict[str, Annotation],
    label_map: LabelMap,
    options: LabelOptions,
    report: ApplyReport,
) -> list[Interaction]:
    """Label each matched interaction; returns the relabelled ones to write.

    Fills ``report.labelled`` and ``report.problems``; an annotation that
    fails, or labels too few frames, goes to ``report.failures``.
    """
    updates = []
    for iid, ann in matched.items():
        inter = ds.interaction(iid)
        # annotation time is video time: a trimmed extraction's frame 0 sits
        # at its start offset in the video (the manifest's source fragment)
        offset = parse_source(str(inter.meta.get("source", "")))[1]
        try:
            labels = label_frames(ann, label_map, options, timestamps=inter.timestamps + offset)
        except AnnotationError as exc:
            report.failures.append(str(exc))
            continue
        report.problems += labels.problems
        if len(labels) < MIN_FRAMES:
            report.failures.append(
                f"{ann.file}: only {len(labels)} frame(s) of {iid!r} are labelled, an interaction"
                f" needs at least {MIN_FRAMES}"
            )
            continue
        updates.append(_relabelled(inter, labels))
        report.labelled[iid] = labels
    return updates


def _candidate_ids(media: str, path: Path, n_in_file: int) -> list[str]:
    """Interaction ids an annotation may belong to: the video it names, else its file.

    Each name is taken as is and as :func:`interaction_id_from_name` makes
    ids from file names (NFC, odd characters to ``_``), so ``Ölgemälde 2.mp4``
    finds the interaction ``Ölgemälde_2``.
    """
    names = [media_stem(media)] + ([path.stem] if n_in_file == 1 else [])
    out: list[str] = []
    for name in names:
        for c in (unicodedata.normalize("NFC", name), interaction_id_from_name(name)):
            if name and c not in out:
                out.append(c)
    return out


def _relabelled(inter: Interaction, labels: FrameLabels) -> Interaction:
    keep = labels.frames
    meta = dict(inter.meta)
    if labels.opener is not None:
        meta["opener"] = labels.opener
    ut = meta.get("utterance_s")
    if keep[0] > 0 and ut is not None and not (isinstance(ut, float) and np.isnan(ut)):
        meta["utterance_s"] = float(ut) - float(inter.timestamps[keep[0]] - inter.timestamps[0])
    return replace(
        inter,
        features=inter.features[keep],
        labels=np.asarray(labels.labels, dtype=object),
        timestamps=inter.timestamps[keep],
        meta=meta,
        detected=None if inter.detected is None else inter.detected[keep],
    )
