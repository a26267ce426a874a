import os

import pytest

from ist.io import atomic_path, read_json, write_json


def test_atomic_write_replaces_whole_file_with_umask_permissions(tmp_path):
    path = tmp_path / "m.json"
    write_json(path, {"a": 1})
    write_json(path, {"a": 2})
    assert read_json(path) == {"a": 2}
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]


def test_failed_write_leaves_previous_output_and_no_temp_file(tmp_path):
    path = tmp_path / "fig.png"
    path.write_bytes(b"old")

    def half_write(tmp: str) -> None:
        assert tmp.endswith(".png")  # writers that pick the format by name see the real suffix
        open(tmp, "wb").write(b"half")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        atomic_path(path, half_write, suffix=".png")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]
