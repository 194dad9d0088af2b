"""Labels from annotation tools: ELAN, Label Studio, BORIS and plain CSV.

Import time segments, map the tool's labels to ``wait``/``speak``/``listen``,
turn them into per-frame labels at 10 fps (rule: a frame at ``t = i / 10``
takes the label of the segment with ``start <= t < end``; see ``_frames``),
report overlaps, gaps, unmapped labels and segments past the video's end, and
write labels back to ELAN for review. Reading and writing are in ``io``; the
rest is pure.
"""

from sayhi.data.annotations._audio import propose_labels
from sayhi.data.annotations._formats import media_stem
from sayhi.data.annotations._frames import (
    FrameLabels,
    label_frames,
    labels_to_segments,
    trimmed_frame_times,
)
from sayhi.data.annotations._model import (
    FORMATS,
    GAP_POLICIES,
    Annotation,
    LabelMap,
    LabelOptions,
    Problem,
    ReadOptions,
    Segment,
)
from sayhi.data.annotations.io import (
    ApplyReport,
    apply_annotations,
    detect_format,
    export_eaf,
    find_annotation_files,
    parse_map_options,
    read_annotation,
    read_annotations,
    read_label_map,
    write_eaf,
    write_labels_csv,
)

__all__ = [
    "FORMATS", "GAP_POLICIES", "Annotation", "ApplyReport", "FrameLabels", "LabelMap",
    "LabelOptions", "Problem", "ReadOptions", "Segment", "apply_annotations",
    "detect_format", "export_eaf", "find_annotation_files", "label_frames",
    "labels_to_segments",
    "media_stem", "parse_map_options", "propose_labels", "read_annotation", "read_annotations",
    "read_label_map", "trimmed_frame_times", "write_eaf", "write_labels_csv",
]  # fmt: skip
