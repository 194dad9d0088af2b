"""Knowledge bases from someone else: YAML tags never build objects, aliases never blow up."""

from __future__ import annotations

import time

import pytest

from sayhi.server import KnowledgeBaseError, load_knowledge_base


@pytest.mark.parametrize(
    "tagged",
    [
        "!!python/object/apply:os.system [\"touch '{marker}'\"]",
        "!!python/object/new:subprocess.Popen [[touch, '{marker}']]",
        "!!python/name:builtins.exec",
        "!!python/object/apply:builtins.exec [\"open('{marker}', 'w').write('ran')\"]",
    ],
)
def test_python_tags_are_refused_and_never_run(tmp_path, tagged):
    marker = tmp_path / "payload-ran"
    path = tmp_path / "kb.yaml"
    path.write_text(
        "name: hostile\nlanguages: [en]\nfallback: {en: sorry}\nintents:\n"
        f"  - id: x\n    examples: {{en: [hi]}}\n    answer: {{en: {tagged.format(marker=marker)}}}\n"
    )
    with pytest.raises(KnowledgeBaseError, match="kb.yaml") as err:
        load_knowledge_base(path)
    assert "\n" not in str(err.value)
    time.sleep(0.2)  # a started process would have written it by now
    assert not marker.exists()


def test_alias_bomb_is_refused_quickly(tmp_path):
    levels = "".join(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]\n" for i in range(1, 10))
    path = tmp_path / "kb.yaml"
    path.write_text(
        "l0: &l0 [laugh, laugh]\n" + levels + "name: bomb\nlanguages: [en]\n"
        "fallback: {en: sorry}\nintents:\n  - id: x\n    examples: {en: *l9}\n    answer: {en: hi}\n"
    )
    t0 = time.perf_counter()
    with pytest.raises(KnowledgeBaseError):
        load_knowledge_base(path)
    assert time.perf_counter() - t0 < 5
