"""Datasets and annotation files from someone else: reading them never runs what they carry.

A dataset is parquet tables plus JSON/CSV (never pickles); an ``.eaf`` is
refused if it declares a DTD or entities (no entity expansion); mapping files
are read with ``yaml.safe_load``. Each hostile file carries a payload that
would write a marker file if it ran; the marker must stay absent.
"""

from __future__ import annotations

import pickle
import re
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from sayhi.data import DatasetInfo, open_dataset, read_table, write_dataset
from sayhi.data.annotations import ReadOptions, read_annotations
from sayhi.errors import AnnotationError, ConfigError, DatasetError

ROOT = Path(__file__).resolve().parents[2]
SAMPLE_EAF = Path(__file__).parent / "annotations" / "elan_sample_3.0.eaf"


class _Payload:
    """Unpickling this writes the marker."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('ran')",))


@pytest.fixture
def marker(tmp_path):
    return tmp_path / "payload-ran"


def _pickle_payload(marker: Path) -> bytes:
    data = pickle.dumps(_Payload(marker))
    assert not marker.exists()
    return data


def _read_everything(root: Path) -> str | None:
    """What sayhi does with a dataset: open and check it, read every table both ways.

    Returns None when all was read, or the message of the :class:`DatasetError`
    that refused it (refusing is fine; running the payload is not).
    """
    try:
        ds = open_dataset(root)
        for interaction_id in ds.ids:
            ds.interaction(interaction_id)
            read_table(ds.path_of(interaction_id))
    except DatasetError as exc:
        return str(exc)
    return None


def test_the_payload_writes_the_marker_when_it_is_unpickled(marker):
    """The positive control of the tests below: an absent marker means the payload did not run."""
    pickle.loads(_pickle_payload(marker))
    assert marker.read_text() == "ran"


def _rewrite(path: Path, table: pa.Table) -> None:
    pq.write_table(table, path)


def test_extension_type_claiming_a_pickle_is_not_unpickled(tmp_path, interactions, marker):
    """pyarrow < 14.0.1 unpickled 'arrow.py_extension_type' metadata (CVE-2023-47248)."""
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    path = root / "interactions" / "int-003.parquet"
    table = pq.read_table(path)
    field = pa.field("evil", pa.binary(), metadata={
        b"ARROW:extension:name": b"arrow.py_extension_type",
        b"ARROW:extension:metadata": _pickle_payload(marker),
    })  # fmt: skip
    column = pa.array([b"x"] * table.num_rows, type=pa.binary())
    _rewrite(path, table.append_column(field, column))
    refused = _read_everything(root)
    assert not marker.exists()
    # read as the plain binary column it is (pyarrow >= 14.0.1), or refused naming the table
    assert refused is None or "int-003" in refused, refused
    evil = pq.read_table(path).schema.field("evil")
    assert evil.type == pa.binary()
    assert read_table(path)["evil"].iloc[0] == b"x"


def test_the_required_pyarrow_is_one_that_never_unpickles_extension_types():
    """CVE-2023-47248 is fixed in pyarrow 14.0.1: the declared minimum and the installed one."""
    import tomllib

    from packaging.version import Version

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    (req,) = [r for r in project["dependencies"] if re.match(r"pyarrow\b", r)]
    minimum = re.search(r">=\s*([\d.]+)", req)
    assert minimum and Version(minimum.group(1)) >= Version("14.0.1"), req
    assert Version(pa.__version__) >= Version("14.0.1")


def test_pandas_metadata_and_pickled_bytes_are_never_unpickled(tmp_path, interactions, marker):
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    path = root / "interactions" / "int-004.parquet"
    table = pq.read_table(path)
    blob = _pickle_payload(marker)
    table = table.append_column("pickled", pa.array([blob] * table.num_rows, type=pa.binary()))
    meta = dict(table.schema.metadata or {})
    meta[b"pandas"] = (
        b'{"index_columns": [], "column_indexes": [], "columns": [{"name": "pickled", '
        b'"field_name": "pickled", "pandas_type": "object", "numpy_type": "object", '
        b'"metadata": {"encoding": "pickle"}}], "pandas_version": "2.2.0"}'
    )
    _rewrite(path, table.replace_schema_metadata(meta))
    _read_everything(root)
    df = read_table(path)  # the bytes come back as bytes
    assert df["pickled"].iloc[0] == blob
    assert not marker.exists()


def test_dataset_info_is_json_not_a_pickle(tmp_path, interactions, marker):
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    (root / "info.json").write_bytes(_pickle_payload(marker))
    with pytest.raises(DatasetError, match="info.json"):
        open_dataset(root)
    assert not marker.exists()


def _eaf_with(doctype: str, author: str) -> str:
    text = SAMPLE_EAF.read_text()
    head, rest = text.split("?>", 1)
    assert 'AUTHOR=""' in rest
    return head + "?>\n" + doctype + rest.replace('AUTHOR=""', f'AUTHOR="{author}"', 1)


def _laughs(levels: int) -> str:
    ents = '<!ENTITY l0 "laughlaugh">' + "".join(
        f'<!ENTITY l{i} "{f"&l{i - 1};" * 10}">' for i in range(1, levels + 1)
    )
    return f"<!DOCTYPE ANNOTATION_DOCUMENT [{ents}]>"


@pytest.mark.parametrize(
    "doctype, author",
    [
        (_laughs(9), "&l9;"),  # a billion laughs: 10 GB once expanded
        (_laughs(5), "&l5;"),  # 1 MB: small enough for expat's amplification limit
        ('<!DOCTYPE ANNOTATION_DOCUMENT [<!ENTITY x SYSTEM "file:///etc/passwd">]>', "&x;"),
        ('<!DOCTYPE ANNOTATION_DOCUMENT [<!ENTITY % p SYSTEM "http://127.0.0.1:9/x.dtd"> %p;]>',
         ""),
        ('<!DOCTYPE ANNOTATION_DOCUMENT SYSTEM "http://127.0.0.1:9/eaf.dtd">', ""),
    ],
    ids=["billion-laughs", "small-expansion", "external-entity", "parameter-entity", "dtd-url"],
)  # fmt: skip
def test_eaf_with_a_dtd_or_entities_is_refused(tmp_path, doctype, author):
    path = tmp_path / "hostile.eaf"
    path.write_text(_eaf_with(doctype, author))
    t0 = time.perf_counter()
    with pytest.raises(AnnotationError, match="declares a DTD or XML entities") as err:
        read_annotations(path)
    assert time.perf_counter() - t0 < 5 and str(path) in str(err.value)
    assert "\n" not in str(err.value) and "laughlaugh" not in str(err.value)


def test_plain_eaf_still_reads():
    (found,) = read_annotations(SAMPLE_EAF, ReadOptions(tier="gestures"))
    assert len(found.segments) == 1197


def test_label_mapping_yaml_is_read_safely(tmp_path, marker):
    from sayhi.data.annotations.io import read_label_map

    path = tmp_path / "mapping.yaml"
    path.write_text(f"!!python/object/apply:os.system [\"touch '{marker}'\"]\n")
    with pytest.raises(ConfigError, match="mapping.yaml' does not parse"):
        read_label_map(path)
    assert not marker.exists()


# Calls that turn bytes into live objects, and the only places allowed to make them.
_UNSAFE = {
    r"\bpickle\.loads?\(": set(),
    r"\bcloudpickle\.loads?\(": set(),
    r"\bdill\.loads?\(": set(),
    r"\bjoblib\.load\(": set(),
    r"\btorch\.load\(": set(),
    r"\byaml\.(unsafe_load|full_load|load_all)\(": set(),
    r"yaml\.(Unsafe|Full)?Loader\b": set(),
    r"allow_pickle\s*=\s*True": set(),
    r"\b(sio|skops\.io)\.loads?\(": {"src/sayhi/models/_skops.py"},
    r"\bmarshal\.loads?\(": set(),
    r"\bshelve\.open\(": set(),
    r"xml\.etree\.ElementTree\.(parse|fromstring|XML)\(|\bET\.(parse|fromstring|XML)\(": set(),
    r"\bminidom\.parse": set(),
    r"\blxml\b": set(),
}


def test_no_unsafe_deserialiser_anywhere_in_sayhi():
    """A static guard: a new reader of untrusted files must not bring back pickle & co."""
    hits = []
    for path in sorted((ROOT / "src" / "sayhi").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for n, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            for pattern, allowed in _UNSAFE.items():
                if re.search(pattern, code) and rel not in allowed:
                    hits.append(f"{rel}:{n}: {line.strip()}")
    assert not hits, "\n".join(hits)
    yaml_loads = [
        f"{p.relative_to(ROOT)}:{n}"
        for p in (ROOT / "src" / "sayhi").rglob("*.py")
        for n, line in enumerate(p.read_text().splitlines(), 1)
        if re.search(r"\byaml\.load\(", line) and "SafeLoader" not in line and "_LineLoader" not in line
    ]  # fmt: skip
    assert not yaml_loads, yaml_loads
