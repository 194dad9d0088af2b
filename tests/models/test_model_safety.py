"""Model folders from someone else: hostile ones are refused before anything in them runs.

Each hostile folder starts from a real saved timing model and is altered as
an attacker would, fixing up the manifest's hashes too (so the allow-list,
not only the hashes, is what refuses it). Each payload would write a marker
file when built; every test asserts the refusal is a ModelError and the
marker is absent. ``test_payload_runs_without_the_allow_list`` proves each
payload is real: loaded the way sayhi used to (trusting what the file asks
for), it does write its marker.
"""

from __future__ import annotations

import importlib
import io
import json
import os
import shutil
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import skops.io as sio

from sayhi.cli import main
from sayhi.errors import ModelError
from sayhi.models import (
    BlockRNNForecaster,
    ModelBundle,
    _skops,
    file_hashes,
    load_action_classifier,
    load_bundle,
    make_action_classifier,
    register_trusted_types,
    save_action_classifier,
    save_bundle,
    trusted_types,
    verify_model_folder,
)
from sayhi.schema import N_FEATURES
from sayhi.timing import load_policy

LABELS3 = np.array(["listen", "speak", "wait"], dtype=object)


def _xy(n=120, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.random((n, N_FEATURES), dtype=np.float32)
    return X, LABELS3[(X[:, 200] * 2.99).astype(int)]


def _untrained_block_rnn() -> BlockRNNForecaster:
    """A BlockRNN with randomly initialised weights: enough to write a real weights file."""
    from sayhi.models._forecast_net import BlockRNNNet

    fc = BlockRNNForecaster(hidden_dim=4)
    fc.n_features_in_ = N_FEATURES
    fc.network_ = BlockRNNNet(**fc.network_config(N_FEATURES)).eval()
    return fc


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A real timing-model folder (SVC) and a random-forest one, written by save_bundle."""
    X, y = _xy()
    root = tmp_path_factory.mktemp("models")
    out = {}
    for kind in ("svc", "rf"):
        params = {"n_estimators": 3} if kind == "rf" else {}
        action = make_action_classifier(kind, "all", **params).fit(X, y)
        bundle = ModelBundle(_untrained_block_rnn(), action, kind, "all", {"n_frames": len(X)})
        out[kind] = save_bundle(bundle, root / kind)
    return out


@pytest.fixture
def model(saved, tmp_path):
    return Path(shutil.copytree(saved["svc"], tmp_path / "model"))


@pytest.fixture
def marker(tmp_path):
    return tmp_path / "payload-ran"


# -- crafting -------------------------------------------------------------------


def _json(value) -> dict:
    return {"__class__": "str", "__module__": "builtins", "__loader__": "JsonNode",
            "content": json.dumps(value), "is_json": True}  # fmt: skip


def _tuple(*items) -> dict:
    return {"__class__": "tuple", "__module__": "builtins", "__loader__": "TupleNode",
            "content": list(items)}  # fmt: skip


def _dict(**items) -> dict:
    key_type = {"__class__": "str", "__module__": "builtins", "__loader__": "TypeNode"}
    return {"__class__": "dict", "__module__": "builtins", "__loader__": "DictNode",
            "content": items, "key_types": {"__class__": "list", "__module__": "builtins",
            "__loader__": "ListNode", "content": [key_type] * len(items)}}  # fmt: skip


def _node(loader: str, full_name: str, **fields) -> dict:
    module, _, cls = full_name.rpartition(".")
    return {"__class__": cls, "__module__": module, "__loader__": loader, **fields}


def _read(path: Path) -> tuple[dict, dict[str, bytes]]:
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    return json.loads(members.pop("schema.json")), members


def _write(path: Path, schema: dict, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("schema.json", json.dumps(schema))
        for name, data in members.items():
            z.writestr(name, data)


def _find(tree, cls: str) -> dict:
    """The first node of class ``cls`` in a schema."""
    stack = [tree]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            if item.get("__class__") == cls and "__loader__" in item:
                return item
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    raise LookupError(cls)


def _rehash(folder: Path) -> None:
    """Fix the manifests' hashes after an edit, as an attacker would."""
    for manifest_path in sorted(folder.rglob("manifest.json"), key=lambda p: -len(p.parts)):
        manifest = json.loads(manifest_path.read_text())
        manifest["files"] = file_hashes(manifest_path.parent)
        manifest_path.write_text(json.dumps(manifest))


def _inject(model: Path, payload: dict, members: dict[str, bytes] | None = None) -> Path:
    """Put ``payload`` in place of the SVC's ``C`` (built while the SVC is rebuilt)."""
    path = model / "action.skops"
    schema, stored = _read(path)
    _find(schema, "SVC")["content"]["content"]["C"] = payload
    _write(path, schema, {**stored, **(members or {})})
    _rehash(model)
    return path


def _npy(array: np.ndarray, allow_pickle: bool = False) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=allow_pickle)
    return buf.getvalue()


def _code(marker: Path) -> str:
    return f"open({str(marker)!r}, 'w').write('ran')"


class _Pickled:
    """An object whose unpickling writes the marker (for pickle-based payloads)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('ran')",))


def _payloads(marker: Path) -> dict[str, tuple[dict, dict[str, bytes]]]:
    """Hostile skops nodes, each of which writes ``marker`` when built."""
    code = _code(marker)
    return {
        "runstring": (_node("ConstructorFromReduceNode", "numpy.testing._private.utils.runstring",
                            content=_tuple(_json(code), _dict())), {}),
        "exec": (_node("ConstructorFromReduceNode", "builtins.exec",
                       content=_tuple(_json(code))), {}),
        "eval": (_node("ConstructorFromReduceNode", "builtins.eval",
                       content=_tuple(_json(f"exec({code!r})"))), {}),
        "os.system": (_node("ConstructorFromReduceNode", "os.system",
                            content=_tuple(_json(f"touch '{marker}'"))), {}),
        "io.open": (_node("ConstructorFromReduceNode", "io.open",
                          content=_tuple(_json(str(marker)), _json("w"))), {}),
        "subprocess.Popen as array type": (
            _node("NdArrayNode", "subprocess.Popen", type="numpy", file="1.npy"),
            {"1.npy": _npy(np.array(["touch", str(marker)]))}),
        "os.system as loss": (_node("LossNode", "os.system", content=_dict(),
                                    __reduce__={"args": _tuple(_json(f"touch '{marker}'"))}), {}),
        "pickled object array": (_node("NdArrayNode", "numpy.ndarray", type="numpy", file="2.npy"),
                                 {"2.npy": _npy(np.array([_Pickled(marker)], dtype=object),
                                                allow_pickle=True)}),
    }  # fmt: skip


PAYLOADS = list(_payloads(Path("x")))


def _wait_for(path: Path, seconds: float = 3.0) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end and not path.exists():
        time.sleep(0.05)
    return path.exists()


def _refused(load, folder, match: str, marker: Path, wait: float = 0.0) -> None:
    """``load(folder)`` raises a one-line ModelError and the marker stays absent.

    ``wait``: how long to watch for the marker (a payload that starts a
    process writes it later).
    """
    with pytest.raises(ModelError, match=match) as info:
        load(folder)
    assert "\n" not in str(info.value)
    assert not _wait_for(marker, wait), "the payload ran"


# -- the payloads are real -------------------------------------------------------------


@pytest.mark.parametrize("name", PAYLOADS)
def test_payload_runs_without_the_allow_list(model, marker, name):
    """Control: trusting what the file asks for (sayhi's old rule) runs each payload."""
    payload, members = _payloads(marker)[name]
    data = _inject(model, payload, members).read_bytes()
    if name == "pickled object array":  # skops refuses pickles itself; np.load would not
        schema, stored = _read(model / "action.skops")
        np.load(io.BytesIO(stored["2.npy"]), allow_pickle=True)
    else:
        try:
            sio.loads(data, trusted=sio.get_untrusted_types(data=data))
        except Exception:  # noqa: BLE001  the payload runs before anything fails
            pass
    assert _wait_for(marker), f"payload {name} did not run: the test would prove nothing"


@pytest.mark.parametrize("name", PAYLOADS)
@pytest.mark.parametrize("how", ["load_bundle", "load_policy", "verify", "action file"])
def test_hostile_skops_node_is_refused_before_anything_runs(model, marker, name, how, monkeypatch):
    payload, members = _payloads(marker)[name]
    _inject(model, payload, members)

    def never(*args, **kwargs):  # the audit must refuse before skops builds anything
        raise AssertionError("skops was asked to build a hostile file")

    monkeypatch.setattr(sio, "loads", never)
    load = {"load_bundle": load_bundle, "load_policy": load_policy,
            "verify": verify_model_folder,
            "action file": lambda m: load_action_classifier(m / "action.skops")}[how]  # fmt: skip
    _refused(load, model, "action.skops", marker, wait=0.5 if "Popen" in name else 0.0)


def test_refusal_names_the_file_and_the_type(model, marker):
    payload, _ = _payloads(marker)["runstring"]
    _inject(model, payload)
    with pytest.raises(ModelError) as info:
        load_bundle(model)
    msg = str(info.value)
    assert f"'{model / 'action.skops'}'" in msg
    assert "numpy.testing._private.utils.runstring" in msg and "ConstructorFromReduceNode" in msg


@pytest.mark.parametrize(
    "node, match",
    [
        (_node("FunctionNode", "builtins.open"), "FunctionNode"),
        (_node("FunctionNode", "numpy.testing._private.utils.runstring"), "FunctionNode"),
        (_node("TypeNode", "os.system"), "type os.system"),
        (_node("ObjectNode", "subprocess.Popen", content=_dict()), "type subprocess.Popen"),
        (_node("MethodNode", "sklearn.svm._classes.SVC",
               content={"func": "fit", "obj": _node("ObjectNode", "sklearn.svm._classes.SVC")}),
         "MethodNode"),
        (_node("PartialNode", "functools.partial", content={}), "PartialNode"),
        (_node("OperatorFuncNode", "operator.attrgetter", attrs=_tuple()), "OperatorFuncNode"),
        # skops trusts every scikit-learn estimator by default; sayhi only its list
        (_node("ObjectNode", "sklearn.svm._classes.LinearSVC", content=_dict()),
         "type sklearn.svm._classes.LinearSVC"),
        (_node("DictNode", "collections.OrderedDict", content={},
               key_types=_node("ListNode", "builtins.list", content=[])),
         "type collections.OrderedDict"),
        (_node("SomeFutureNode", "builtins.str"), "SomeFutureNode"),
        ({"__loader__": "ObjectNode", "__module__": ["sklearn"], "__class__": "SVC"}, "malformed"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)  # fmt: skip
def test_nodes_outside_the_list_are_refused(model, marker, node, match):
    _inject(model, node)
    _refused(load_bundle, model, match, marker)


def test_random_generator_naming_a_non_bit_generator_is_refused(model, marker):
    state = _dict(bit_generator=_json("seed"), state=_dict())
    node = _node("RandomGeneratorNode", "numpy.random._generator.Generator",
                 content={"bit_generator": state, "seed_seq": _dict()})  # fmt: skip
    _inject(model, node)
    _refused(load_bundle, model, "numpy.random.seed as a bit generator", marker)


# -- arrays and the archive ------------------------------------------------------------


def test_array_header_claiming_more_than_it_holds_is_refused(model, marker):
    header = _npy(np.zeros(1))  # a real header, then the shape rewritten
    fake = header.replace(b"(1,)", b"(1000000000000,)")
    _inject(model, _node("NdArrayNode", "numpy.ndarray", type="numpy", file="9.npy"),
            {"9.npy": fake})  # fmt: skip
    _refused(load_bundle, model, r"declares shape \(1000000000000,\)", marker)


def test_file_beyond_the_size_bound_is_refused(model, marker, monkeypatch):
    monkeypatch.setattr(_skops, "MAX_UNPACKED_BYTES", 1 << 20)  # the real SVC file is 1.7 MB
    _refused(load_bundle, model, "is larger than 1.0 MiB", marker)


def test_zip_bomb_is_refused_before_unpacking(model, marker, monkeypatch):
    """30 MB of zeros deflate to 30 kB: the bound is on what the file unpacks to."""
    path = model / "action.skops"
    schema, members = _read(path)
    _find(schema, "SVC")["content"]["content"]["C"] = _node(
        "NdArrayNode", "numpy.ndarray", type="numpy", file="8.npy"
    )
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("schema.json", json.dumps(schema))
        for name, data in {**members, "8.npy": _npy(np.zeros(30 << 17))}.items():
            z.writestr(name, data)
    _rehash(model)
    assert path.stat().st_size < 20 << 20
    monkeypatch.setattr(_skops, "MAX_UNPACKED_BYTES", 20 << 20)
    _refused(load_bundle, model, "unpacks to more than 20.0 MiB", marker)


def test_one_array_referenced_over_and_over_is_refused(model, marker, monkeypatch):
    big = _npy(np.zeros(100_000))  # 0.8 MB, referenced 50 times: 40 MB of copies
    node = _node(
        "ListNode",
        "builtins.list",
        content=[_node("NdArrayNode", "numpy.ndarray", type="numpy", file="7.npy")] * 50,
    )
    monkeypatch.setattr(_skops, "MAX_UNPACKED_BYTES", 20 << 20)
    _inject(model, node, {"7.npy": big})  # fmt: skip
    _refused(load_bundle, model, "references more than", marker)


@pytest.mark.parametrize("name", ["../../outside.npy", "evil.pkl", "1.npy/../x"])
def test_archive_entries_skops_never_writes_are_refused(model, marker, name):
    path = model / "action.skops"
    schema, members = _read(path)
    _write(path, schema, {**members, name: b"x"})
    _rehash(model)
    _refused(load_bundle, model, "not a skops file sayhi writes", marker)


def test_deeply_nested_schema_is_a_clean_refusal(model, marker):
    path = model / "action.skops"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("schema.json", "[" * 100_000 + "]" * 100_000)
    _rehash(model)
    _refused(load_bundle, model, "schema.json is not valid JSON", marker)


def test_garbage_instead_of_a_skops_file(model, marker):
    (model / "action.skops").write_bytes(b"PK\x03\x04 not really a zip")
    _rehash(model)
    _refused(load_bundle, model, "not a readable skops file", marker)


# -- contents native code would index unchecked -------------------------------------------


def _edit_array(model: Path, owner_cls: str, key: str, edit) -> None:
    """Load the .npy that ``owner_cls``'s attribute ``key`` points to, edit it, store it back."""
    path = model / "action.skops"
    schema, members = _read(path)
    node = _find(schema, owner_cls)["content"]["content"][key]
    array = np.load(io.BytesIO(members[node["file"]]))
    members[node["file"]] = _npy(edit(array.copy()))
    _write(path, schema, members)
    _rehash(model)


def _left_child_out_of_range(nodes):
    nodes["left_child"][0] = 10**11
    return nodes


def _left_child_backwards(nodes):
    inner = np.flatnonzero(nodes["left_child"] != -1)
    nodes["left_child"][inner[-1]] = 0  # a loop back to the root: predict never ends
    return nodes


@pytest.mark.parametrize("edit", [_left_child_out_of_range, _left_child_backwards])
def test_forest_tree_with_bad_child_index_is_refused(saved, tmp_path, marker, edit):
    model = Path(shutil.copytree(saved["rf"], tmp_path / "rf"))
    _edit_array(model, "Tree", "nodes", edit)
    _refused(load_bundle, model, "child index is out of range or points backwards", marker)


def test_forest_tree_splitting_on_a_missing_feature_is_refused(saved, tmp_path, marker):
    model = Path(shutil.copytree(saved["rf"], tmp_path / "rf"))

    def far_feature(nodes):
        nodes["feature"][0] = 10**6
        return nodes

    _edit_array(model, "Tree", "nodes", far_feature)
    _refused(load_bundle, model, "splits on a feature outside", marker)


def test_svc_with_inconsistent_support_vectors_is_refused(model, marker):
    _edit_array(model, "SVC", "_n_support", lambda n: n * 2)
    _refused(load_bundle, model, "support-vector counts do not add up", marker)


def test_feature_selector_reading_other_columns_is_refused(model, marker):
    """Not memory safety but silent wrongness: a selector whose columns are not its groups'."""
    path = model / "action.skops"
    schema, members = _read(path)
    indices = _find(schema, "FeatureSelection")["content"]["content"]["indices"]["content"]
    indices[0], indices[1] = indices[1], indices[0]
    _write(path, schema, members)
    _rehash(model)
    _refused(load_bundle, model, "columns are not those of its groups 'all'", marker)


# -- the folder and its manifest ---------------------------------------------------------------


def test_saved_folders_list_every_file_with_its_hash(model):
    manifest = json.loads((model / "manifest.json").read_text())
    assert sorted(manifest["files"]) == ["action.skops", "forecaster/manifest.json",
                                         "forecaster/weights.safetensors"]  # fmt: skip
    assert manifest["format_version"] == 2
    assert load_bundle(model).action_kind == "svc"


def test_changed_file_is_refused(model, marker):
    data = bytearray((model / "action.skops").read_bytes())
    data[-100] ^= 1
    (model / "action.skops").write_bytes(bytes(data))
    _refused(load_bundle, model, "action.skops' differs from the file the model was saved", marker)


def test_changed_nested_file_is_refused_by_the_outer_manifest(model, marker):
    weights = model / "forecaster" / "weights.safetensors"
    weights.write_bytes(weights.read_bytes()[:-4] + b"\0\0\0\0")
    _refused(load_bundle, model, "weights.safetensors' differs", marker)


def test_extra_file_is_refused(model, marker):
    (model / "forecaster" / "extra.pkl").write_bytes(b"\x80\x04K\x01.")
    _refused(load_bundle, model, "holds 'forecaster/extra.pkl', which its manifest does not list",
             marker)  # fmt: skip


def test_missing_file_is_refused(model, marker):
    (model / "action.skops").unlink()
    _refused(load_bundle, model, "lacks 'action.skops', listed in its manifest", marker)


def test_symlinked_file_is_refused(model, marker, tmp_path):
    outside = tmp_path / "elsewhere.skops"
    shutil.move(model / "action.skops", outside)
    os.symlink(outside, model / "action.skops")
    _refused(load_bundle, model, "symbolic link 'action.skops'", marker)


def test_symlinked_folder_is_refused(model, marker, tmp_path):
    shutil.move(model / "forecaster", tmp_path / "fc")
    os.symlink(tmp_path / "fc", model / "forecaster")
    _refused(load_bundle, model, "symbolic link 'forecaster'", marker)


def test_symlinked_manifest_is_refused(model, marker, tmp_path):
    shutil.move(model / "manifest.json", tmp_path / "m.json")
    os.symlink(tmp_path / "m.json", model / "manifest.json")
    _refused(load_bundle, model, "not a plain file", marker)


@pytest.mark.parametrize("rel", ["../outside.skops", "/etc/passwd", "a/../../b", "./action.skops"])
def test_manifest_listing_a_path_outside_the_folder_is_refused(model, marker, rel):
    manifest = json.loads((model / "manifest.json").read_text())
    manifest["files"][rel] = {"sha256": "0" * 64, "bytes": 1}
    (model / "manifest.json").write_text(json.dumps(manifest))
    _refused(load_bundle, model, "which is not a file inside the folder", marker)


@pytest.mark.parametrize("weights", ["../../action.skops", "/etc/passwd", "manifest.json"])
def test_manifest_naming_weights_outside_its_files_is_refused(model, marker, weights):
    path = model / "forecaster" / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest["weights"] = weights
    path.write_text(json.dumps(manifest))
    _rehash(model)
    _refused(load_bundle, model, "no weights file", marker)


def test_forecaster_weights_that_are_a_pickle_are_refused(model, marker):
    import torch

    torch.save({"w": _Pickled(marker)}, model / "forecaster" / "weights.safetensors")
    _rehash(model)
    for load in (load_bundle, verify_model_folder):
        _refused(load, model, "weights.safetensors' (does not hold|is not a safetensors)", marker)


def test_folder_saved_before_file_hashes_is_refused_with_retrain(model, marker):
    manifest = json.loads((model / "manifest.json").read_text())
    manifest["format_version"] = 1
    del manifest["files"]
    (model / "manifest.json").write_text(json.dumps(manifest))
    _refused(load_bundle, model, "saved by an older sayhi without file hashes.*retrain", marker)


def test_cli_refuses_a_hostile_folder_in_one_line(model, marker, tmp_path, capsys):
    payload, _ = _payloads(marker)["os.system"]
    _inject(model, payload)
    assert main(["models", "verify", str(model)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: ") and "os.system" in err
    assert main(["evaluate", str(model), str(tmp_path / "no-dataset")]) == 2
    assert "os.system" in capsys.readouterr().err
    assert not marker.exists()


def test_verify_prints_what_the_folder_holds(saved, capsys):
    assert main(["models", "verify", str(saved["svc"])]) == 0
    out = capsys.readouterr().out
    for text in ("kind: sayhi.timing-model", "feature schema mediapipe-", "action_kind svc",
                 "training: n_frames 120", "scikit-learn", "skops: ", "all on sayhi's list",
                 "safetensors: ", "kind: forecaster", "fingerprint", "nothing was loaded"):  # fmt: skip
        assert text in out, text


# -- the list covers every model sayhi and its policies train -----------------------------------


def _policy_estimators():
    from sklearn.compose import ColumnTransformer
    from sklearn.decomposition import PCA
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler

    columns = ColumnTransformer([("scale", StandardScaler(), slice(0, 50)),
                                 ("pca", PCA(4), list(range(50, 300)))])  # fmt: skip
    return {
        "hgb": Pipeline([("cols", columns), ("clf", HistGradientBoostingClassifier(
            max_iter=5, early_stopping=True, validation_fraction=0.2, random_state=0))]),
        "hgb-binary": HistGradientBoostingClassifier(max_iter=3),
        "logistic": Pipeline([("scale", StandardScaler()), ("pca", PCA(8)),
                              ("clf", LogisticRegression(max_iter=200))]),
    }  # fmt: skip


@pytest.mark.parametrize("groups", ["all", "face", "all+distance", "face+blendshapes"])
@pytest.mark.parametrize("kind", ["svc", "rf"])
def test_every_action_classifier_sayhi_trains_loads_under_the_list(tmp_path, kind, groups):
    from sayhi.models.action import PAPER_PARAMS

    assert set(PAPER_PARAMS) == {"svc", "rf"}  # a new kind must be added here
    X, y = _xy()
    params = {"n_estimators": 5} if kind == "rf" else {}
    model = make_action_classifier(kind, groups, **params).fit(X, y)
    save_action_classifier(model, tmp_path / "a.skops")
    back = load_action_classifier(tmp_path / "a.skops")
    assert (back.predict(X) == model.predict(X)).all()


@pytest.mark.parametrize("name", list(_policy_estimators()))
def test_policy_estimators_load_under_the_list(name):
    X, y = _xy(200)
    X = X[:, :300]  # the policy estimators need not read every column; binning every column is slow
    model = _policy_estimators()[name]
    if name == "hgb-binary":
        y = (y == "wait").astype(int)
    model.fit(X, y)
    back = _skops.load_skops(name, sio.dumps(model))
    assert (back.predict(X) == model.predict(X)).all()


def test_every_trusted_name_is_a_class():
    """No callables, no prefixes: each entry imports as exactly one class."""
    for loader, names in trusted_types().items():
        for name in names:
            module, _, attr = name.rpartition(".")
            obj = getattr(importlib.import_module(module), attr)
            assert isinstance(obj, type), f"{loader}: {name} is not a class"
            assert f"{obj.__module__}.{obj.__qualname__}" == name


def test_model_kinds_can_extend_the_list_but_never_with_callers(monkeypatch):
    from sayhi.models import _trusted

    monkeypatch.setattr(_trusted, "_TRUSTED", {k: set(v) for k, v in _trusted._TRUSTED.items()})
    register_trusted_types("ObjectNode", ["sklearn.preprocessing._data.MinMaxScaler"])
    assert "sklearn.preprocessing._data.MinMaxScaler" in trusted_types()["ObjectNode"]
    for loader in ("FunctionNode", "ConstructorFromReduceNode", "MethodNode", "CachedNode"):
        with pytest.raises(ValueError, match="never trusted"):
            register_trusted_types(loader, ["builtins.eval"])
    with pytest.raises(ValueError, match="not full type names"):
        register_trusted_types("ObjectNode", ["sklearn."])
