"""ist.pipeline: checkpoint keys follow the stage's code, not only its params."""

from pathlib import Path

from ist import pipeline


def _project(root: Path) -> None:
    (root / "stages").mkdir()
    (root / "lib").mkdir()
    (root / "stages" / "train.py").write_text("print('train')\n")
    (root / "lib" / "a.py").write_text("A = 1\n")
    (root / "lib" / "notes.txt").write_text("not code\n")
    (root / "data").mkdir()
    (root / "data" / "x.bin").write_bytes(b"data")
    (root / "dvc.yaml").write_text(
        "stages:\n  train:\n    cmd: python stages/train.py\n    deps:\n      - stages/train.py\n      - lib\n"
        "      - data\n  other:\n    cmd: echo\n    deps:\n      - data\n")


def test_checkpoint_path_changes_with_the_stage_code_only(tmp_path, monkeypatch):
    _project(tmp_path)
    monkeypatch.chdir(tmp_path)
    first = pipeline.checkpoint_path("train", {"steps": 10}, 0)
    assert first == pipeline.checkpoint_path("train", {"steps": 10}, 0)  # stable
    assert first != pipeline.checkpoint_path("train", {"steps": 11}, 0)  # params are in the key
    other = pipeline.checkpoint_path("other", 0)

    (tmp_path / "lib" / "notes.txt").write_text("edited, but not code\n")
    (tmp_path / "data" / "x.bin").write_bytes(b"other data")  # data deps are DVC's business, not the key's
    assert pipeline.checkpoint_path("train", {"steps": 10}, 0) == first

    (tmp_path / "lib" / "a.py").write_text("A = 2\n")  # a file inside a directory dep
    second = pipeline.checkpoint_path("train", {"steps": 10}, 0)
    assert second != first
    (tmp_path / "stages" / "train.py").write_text("print('train!')\n")  # the stage script itself
    assert pipeline.checkpoint_path("train", {"steps": 10}, 0) not in (first, second)
    assert pipeline.checkpoint_path("other", 0) == other  # a stage whose code did not change keeps its key
