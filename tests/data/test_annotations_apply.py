"""Labelling an extracted dataset from annotation files, and the ``sayhi labels`` commands."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from sklearn.ensemble import RandomForestClassifier

from interaction_helpers import make_interaction
from sayhi.cli import main
from sayhi.data import DatasetInfo, DatasetWriter, open_dataset
from sayhi.data.annotations import (
    LabelMap,
    Segment,
    apply_annotations,
    read_annotation,
    read_label_map,
    write_eaf,
)
from sayhi.errors import DatasetError
from sayhi.schema import N_FEATURES

DATA = Path(__file__).parent / "annotations"
MAPPING = DATA / "mapping.yaml"


@pytest.fixture
def extracted(tmp_path):
    """An extracted, unlabelled dataset: 4 interactions of 40 frames (4 s)."""
    root = tmp_path / "ds"
    writer = DatasetWriter(root, DatasetInfo(name="extracted"))
    for k in range(4):
        inter = make_interaction(k, n=40, split="train", opener="user")
        meta = {**inter.meta, "opener": "unknown", "utterance_s": 3.0}
        unlabelled = np.full(40, None, dtype=object)
        writer.add(
            type(inter)(inter.interaction_id, inter.features, unlabelled, inter.timestamps, meta),
            require_labels=False,
        )
    with pytest.raises(DatasetError, match="with no label"):
        open_dataset(root)
    return root


@pytest.fixture
def annotation_dir(tmp_path):
    """Annotations for int-000 (ELAN), int-001 (Label Studio by video), int-002 (CSV)."""
    d = tmp_path / "ann"
    d.mkdir()
    write_eaf(
        d / "int-000.eaf",
        {"phase": [Segment(0.0, 2.5, "approach"), Segment(2.5, 4.0, "robot_greets")]},
    )
    tasks = json.loads((DATA / "labelstudio_full.json").read_text())[:1]  # video int-001.mp4
    (d / "project-3-export.json").write_text(json.dumps(tasks))
    (d / "int-002.csv").write_text("start_s,end_s,label\n0.5,2.0,approach\n2.0,4.0,user_greets\n")
    return d


def test_apply_labels_matched_interactions_and_the_dataset_opens_labelled_and_trains(
    extracted, annotation_dir
):
    report = apply_annotations(extracted, [annotation_dir], read_label_map(MAPPING), gaps="wait")
    assert sorted(report.labelled) == ["int-000", "int-001", "int-002"]
    assert report.failures == [] and report.unlabelled == ["int-003"]
    # int-003 has no annotation: label it too, so the whole dataset is labelled
    (annotation_dir / "int-003.csv").write_text("start_s,end_s,label\n0,4,wait\n")
    apply_annotations(extracted, [annotation_dir / "int-003.csv"], LabelMap())
    ds = open_dataset(extracted)  # require_labels=True
    assert list(ds.interaction("int-000").labels[24:26]) == ["wait", "speak"]
    assert list(ds.interaction("int-001").labels[19:21]) == ["wait", "listen"]
    lab2 = ds.interaction("int-002").labels
    assert list(lab2[:5]) == ["wait"] * 5 and lab2[20] == "listen"  # leading gap -> wait
    openers = dict(zip(ds.manifest["interaction_id"], ds.manifest["opener"], strict=True))
    assert openers == {
        "int-000": "robot",
        "int-001": "user",
        "int-002": "user",
        "int-003": "unknown",
    }
    X, y, groups = ds.arrays(None)
    assert X.shape == (160, N_FEATURES) and set(y) == {"wait", "listen", "speak"}
    model = RandomForestClassifier(n_estimators=5, random_state=0).fit(X, y)
    assert set(model.predict(X[:40])) <= {"wait", "listen", "speak"}


def test_apply_with_drop_removes_uncovered_frames_and_moves_utterance_time(
    extracted, annotation_dir
):
    apply_annotations(
        extracted, [annotation_dir / "int-002.csv"], read_label_map(MAPPING), gaps="drop"
    )
    ds = open_dataset(extracted, require_labels=False)
    inter = ds.interaction("int-002")
    assert len(inter) == 35 and inter.timestamps[0] == pytest.approx(0.5)
    assert inter.meta["n_frames"] == 35 and inter.meta["utterance_s"] == pytest.approx(2.5)
    assert set(inter.labels) == {"wait", "listen"}


def test_apply_goes_on_past_a_broken_file_and_reports_it(extracted, annotation_dir):
    (annotation_dir / "int-003.eaf").write_text("<ANNOTATION_DOCUMENT><oops")
    (annotation_dir / "int-999.csv").write_text("start_s,end_s,label\n0,1,wait\n")
    report = apply_annotations(extracted, [annotation_dir], read_label_map(MAPPING))
    assert sorted(report.labelled) == ["int-000", "int-001", "int-002"]
    assert len(report.failures) == 1 and "int-003.eaf: is not a readable ELAN" in report.failures[0]
    unmatched = [p for p in report.problems if p.kind == "unmatched"]
    assert len(unmatched) == 1 and "no interaction 'int-999'" in unmatched[0].message


def test_apply_refuses_an_interaction_annotated_twice(extracted, annotation_dir):
    shutil.copy(annotation_dir / "int-002.csv", annotation_dir / "copy.csv")
    (annotation_dir / "sub").mkdir()
    shutil.copy(annotation_dir / "int-002.csv", annotation_dir / "sub" / "int-002.csv")
    report = apply_annotations(extracted, [annotation_dir], read_label_map(MAPPING))
    assert any("'int-002' is annotated twice" in f for f in report.failures)


def test_apply_rejects_an_annotation_leaving_too_few_frames(extracted, annotation_dir):
    (annotation_dir / "int-003.csv").write_text("start_s,end_s,label\n0,0.5,wait\n")
    report = apply_annotations(extracted, [annotation_dir / "int-003.csv"], LabelMap(), gaps="drop")
    assert report.labelled == {}
    assert "only 5 frame(s) of 'int-003' are labelled" in report.failures[0]


# the commands -----------------------------------------------------------------------------


def test_cli_import_writes_the_frame_table(tmp_path, capsys):
    out = tmp_path / "labels.csv"
    rc = main(
        [
            "labels", "import", str(DATA / "boris_aggregated_events.tsv"),
            "--subject", "No focal subject", "--media", "video_test_25fps_180s.mp4",
            "--map", "s=listen", "--duration", "40", "--out", str(out),
        ]
    )  # fmt: skip
    assert rc == 0
    table = pd.read_csv(out)
    assert list(table.columns) == ["frame", "timestamp_s", "label"] and len(table) == 400
    assert table.loc[18, "label"] == "listen" and table.loc[17, "label"] == "wait"
    captured = capsys.readouterr()
    assert "3 point" in captured.err and "400 frames" in captured.out


def test_cli_import_with_drop_leaves_out_uncovered_frames(tmp_path):
    out = tmp_path / "labels.csv"
    args = ["labels", "import", str(DATA / "labelstudio_min.json"), "--media", "int-001"]
    rc = main([*args, "--map", str(MAPPING), "--duration", "5", "--gaps", "drop", "-o", str(out)])
    assert rc == 0
    assert pd.read_csv(out)["frame"].tolist() == list(range(40))  # 4.0-5.0 s dropped


def test_cli_errors_are_one_line_and_exit_2(tmp_path, capsys):
    rc = main(["labels", "import", str(DATA / "elan_sample_3.0.eaf"), "-o", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1
    assert "has 6 tiers" in err and not (tmp_path / "x").exists()
    rc = main(["labels", "import", "a.csv", "--map", "nonsense", "-o", str(tmp_path / "x")])
    assert rc == 2 and "neither a mapping file nor" in capsys.readouterr().err


def test_cli_apply_exits_nonzero_after_labelling_the_good_ones(extracted, annotation_dir, capsys):
    (annotation_dir / "int-003.json").write_text("{broken")
    rc = main(["labels", "apply", str(extracted), "-a", str(annotation_dir), "--map", str(MAPPING)])
    captured = capsys.readouterr()
    assert rc == 2 and "1 annotation(s) could not be used" in captured.err
    assert "labelled 3 interaction(s)" in captured.out
    ds = open_dataset(extracted, require_labels=False)
    assert ds.interaction("int-001").labels[0] == "wait"


def test_cli_export_predictions_and_labels_to_eaf_round_trips(tmp_path, capsys):
    table = pd.DataFrame(
        {
            "frame": np.arange(30),
            "timestamp_s": np.arange(30) / 10,
            "label": ["wait"] * 10 + ["listen"] * 20,
            "prediction": ["wait"] * 14 + ["listen"] * 16,
        }
    )
    table.to_csv(tmp_path / "pred.csv", index=False)
    out = tmp_path / "review.eaf"
    rc = main(["labels", "export", str(tmp_path / "pred.csv"), "-o", str(out), "-c", "label",
               "-c", "prediction", "--media", str(tmp_path / "int-000.mp4")])  # fmt: skip
    assert rc == 0 and str(out) in capsys.readouterr().out
    pred = read_annotation(out, _tier("prediction"))
    assert [(s.start_s, s.end_s, s.label) for s in pred.segments] == [
        (0.0, 1.4, "wait"),
        (1.4, 3.0, "listen"),
    ]
    assert pred.media == "int-000.mp4"


def test_cli_export_a_dataset_writes_one_eaf_per_interaction(extracted, annotation_dir, tmp_path):
    apply_annotations(extracted, [annotation_dir], read_label_map(MAPPING))
    rc = main(["labels", "export", str(extracted), "-o", str(tmp_path / "eaf")])
    assert rc == 0
    names = sorted(p.name for p in (tmp_path / "eaf").iterdir())
    assert names == ["int-000.eaf", "int-001.eaf", "int-002.eaf", "int-003.eaf"]
    back = read_annotation(tmp_path / "eaf" / "int-000.eaf", _tier("label"))
    assert [(s.start_s, s.end_s, s.label) for s in back.segments] == [
        (0.0, 2.5, "wait"),
        (2.5, 4.0, "speak"),
    ]
    assert back.segments  # int-003 is unlabelled: its file has an empty tier
    assert read_annotation(tmp_path / "eaf" / "int-003.eaf", _tier("label")).segments == ()


def _tier(name):
    from sayhi.data.annotations import ReadOptions

    return ReadOptions(tier=name)


def test_export_reads_an_interaction_parquet_and_names_a_missing_column(extracted, tmp_path):
    from sayhi.data.annotations import export_eaf
    from sayhi.errors import AnnotationError

    parquet = extracted / "interactions" / "int-000.parquet"
    (written,) = export_eaf(parquet, tmp_path / "one.eaf")
    assert read_annotation(written, _tier("label")).segments == ()  # not labelled yet
    with pytest.raises(AnnotationError, match=r"no column\(s\) \['prediction'\]"):
        export_eaf(parquet, tmp_path / "two.eaf", columns=["prediction"])
    assert not (tmp_path / "two.eaf").exists()


def test_apply_matches_each_media_file_of_a_boris_export_to_its_interaction(extracted, tmp_path):
    raw = (DATA / "boris_aggregated_events.tsv").read_bytes()
    renamed = raw.replace(b"video_test_25fps_180s.mp4", b"int-000.mp4").replace(
        b"video_test_25fps_360s.mp4", b"int-001.mp4"
    )
    (tmp_path / "observation-2.tsv").write_bytes(renamed)  # still CRLF
    from sayhi.data.annotations import ReadOptions

    report = apply_annotations(
        extracted,
        [tmp_path / "observation-2.tsv"],
        LabelMap({"s": "listen"}),
        ReadOptions(subject="No focal subject"),
    )
    assert list(report.labelled) == ["int-000"]
    assert list(report.labelled["int-000"].labels[17:19]) == ["wait", "listen"]
    # the second media file's times are observation times (from 227 s): refused with the
    # file, the media file and what to give, not silent wait labels
    (failure,) = report.failures
    assert "observation-2.tsv: media file 'int-001.mp4' was played after ['int-000.mp4']" in (
        failure
    )
    assert "--media-offset int-001=SECONDS" in failure
    # given the offset, it is applied: 227.765 s of observation time is 0.765 s of int-001
    report = apply_annotations(
        extracted,
        [tmp_path / "observation-2.tsv"],
        LabelMap({"s": "listen"}),
        ReadOptions(subject="No focal subject", media_offsets={"int-001": 227.0}),
    )
    assert report.failures == [] and sorted(report.labelled) == ["int-000", "int-001"]
    assert list(report.labelled["int-001"].labels[7:9]) == ["wait", "listen"]


EXPORT_ERRORS = {
    "no time column": ("label\nwait\n", "needs a timestamp_s or frame column"),
    "times not increasing": (
        "timestamp_s,label\n0.1,wait\n0.0,wait\n",
        "timestamps must be numbers, strictly increasing",
    ),
    "not a table": ('"unclosed\n', "is not a readable CSV table"),
}


@pytest.mark.parametrize("case", list(EXPORT_ERRORS))
def test_export_errors(case, tmp_path):
    from sayhi.data.annotations import export_eaf
    from sayhi.errors import AnnotationError

    content, message = EXPORT_ERRORS[case]
    (tmp_path / "t.csv").write_text(content)
    with pytest.raises(AnnotationError, match=message):
        export_eaf(tmp_path / "t.csv", tmp_path / "t.eaf")
    with pytest.raises(AnnotationError, match="no such table or dataset folder"):
        export_eaf(tmp_path / "missing.csv", tmp_path / "t.eaf")
    assert not (tmp_path / "t.eaf").exists()


def test_cli_apply_without_annotation_files(extracted, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    rc = main(["labels", "apply", str(extracted), "-a", str(tmp_path / "empty")])
    assert rc == 2 and "no annotation files in" in capsys.readouterr().err


def _trimmed_copy(root: Path, iid: str, start_s: float) -> None:
    """Mark an interaction as extracted with --start (its source fragment), as extract does."""
    from sayhi.data import source_of

    ds = open_dataset(root, require_labels=False)
    inter = ds.interaction(iid)
    meta = {**inter.meta, "source": source_of(root / "visit.mp4", start_s, start_s + 4.0)}
    from dataclasses import replace

    DatasetWriter(root, ds.info).add(replace(inter, meta=meta), require_labels=False)


def test_apply_labels_a_trimmed_extraction_at_video_time(extracted, tmp_path):
    # extracted with --start 10: frame 0 is video time 10 s. The annotation is in video
    # time: wait until 11.5 s, then listen. Frame k must get the label of 10 + k/10 s.
    _trimmed_copy(extracted, "int-000", 10.0)
    (tmp_path / "int-000.csv").write_text("start_s,end_s,label\n0.0,11.5,wait\n11.5,20.0,listen\n")
    report = apply_annotations(extracted, [tmp_path / "int-000.csv"], LabelMap({}))
    labels = report.labelled["int-000"].labels
    assert list(labels[14:16]) == ["wait", "listen"] and set(labels[15:]) == {"listen"}
    np.testing.assert_allclose(report.labelled["int-000"].timestamps[:2], [10.0, 10.1])
    # the same file through `labels import --start 10` gives the same frames
    out = tmp_path / "imported.csv"
    rc = main(["labels", "import", str(tmp_path / "int-000.csv"), "-o", str(out),
               "--start", "10", "--end", "14"])  # fmt: skip
    assert rc == 0
    imported = pd.read_csv(out)
    assert list(imported["label"][:40]) == list(labels)
    assert imported["timestamp_s"].iloc[15] == pytest.approx(11.5)


def test_unicode_file_names_keep_their_letters_and_match_their_annotation(tmp_path, capsys):
    import unicodedata

    from sayhi.data import interaction_id_from_name

    decomposed = unicodedata.normalize("NFD", "Ölgemälde im Saal")  # as macOS writes it
    iid = interaction_id_from_name(decomposed)
    assert iid == "Ölgemälde_im_Saal" and unicodedata.is_normalized("NFC", iid)
    assert interaction_id_from_name("../../etc/passwd") == ".._etc_passwd".lstrip("._")
    assert interaction_id_from_name("会話 #1") == "会話__1"
    assert len(interaction_id_from_name("ä" * 300).encode()) <= 120
    root = tmp_path / "ds"
    writer = DatasetWriter(root, DatasetInfo(name="unicode"))
    inter = make_interaction(0, n=40, split="train", opener="user")
    writer.add(
        type(inter)(iid, inter.features, np.full(40, None, dtype=object), inter.timestamps,
                    inter.meta),
        require_labels=False,
    )  # fmt: skip
    ann = tmp_path / f"{decomposed}.csv"
    ann.write_text("start_s,end_s,label\n0.0,4.0,listen\n")
    other = tmp_path / "nobody.csv"
    other.write_text("start_s,end_s,label\n0.0,4.0,listen\n")
    rc = main(["labels", "apply", str(root), "-a", str(ann)])
    assert rc == 0, capsys.readouterr().err
    assert set(open_dataset(root).interaction(iid).labels) == {"listen"}
    # an annotation that matches nothing is a non-zero exit, naming it
    rc = main(["labels", "apply", str(root), "-a", str(other)])
    err = capsys.readouterr().err
    assert rc == 2 and "unmatched" in err and "'nobody'" in err


def test_trailing_unmapped_time_is_labelled_and_reported():
    from sayhi.data.annotations import Annotation, LabelOptions, label_frames

    ann = Annotation("t.csv", "", (Segment(0.0, 2.0, "approach"), Segment(2.0, 3.0, "chat")))
    fl = label_frames(ann, LabelMap({"approach": "wait"}), LabelOptions(gaps="wait"))
    assert len(fl) == 30  # to the end of the last segment, mapped or not
    gap = next(p for p in fl.problems if p.kind == "gap")
    assert gap.start_s == 2.0 and "10 frame(s)" in gap.message
    dropped = label_frames(ann, LabelMap({"approach": "wait"}), LabelOptions(gaps="drop"))
    assert len(dropped) == 20 and any(p.kind == "gap" for p in dropped.problems)
