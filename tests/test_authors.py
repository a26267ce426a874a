"""ist.authors reads the authors' legacy checkpoints without running them, and refuses files that try to."""

import io
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from ist import authors as A

ROOT = Path(__file__).resolve().parents[1]
ICA = ROOT / "data" / "authors" / "IcaNet.115.pt"
AC = ROOT / "data" / "authors" / "ActorCritic.6000.pt"


def _legacy(object_pickle: bytes, keys: tuple = ()) -> bytes:
    """A legacy-layout file around a given object pickle (no storage bytes)."""
    out = io.BytesIO()
    for part in (A._MAGIC, 1001, {"protocol_version": 1001, "little_endian": True,
                                  "type_sizes": {"short": 2, "int": 4, "long": 4}}):
        pickle.dump(part, out, protocol=2)
    out.write(object_pickle)
    pickle.dump(list(keys), out, protocol=2)
    return out.getvalue()


class _Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _lines(module: dict, prefix: str = "") -> dict[str, tuple]:
    """{dotted name: (class, {param: shape})} for every module in an inspected tree."""
    out = {prefix: (module["class"], {k: tuple(v["shape"]) for k, v in module["parameters"].items()})}
    for k, v in module["modules"].items():
        out |= _lines(v, f"{prefix}.{k}" if prefix else k)
    return out


def test_both_files_match_their_published_hash_and_hold_the_documented_trees():
    assert A.verify(AC) == A.KNOWN_SHA256["ActorCritic.6000.pt"] == A.sha256(AC)
    assert A.verify(ICA) == A.KNOWN_SHA256["IcaNet.115.pt"]
    ac, ica = A.inspect(AC), A.inspect(ICA)
    assert ac["matches"] and ica["matches"]
    tree = _lines(ac["module"])
    assert tree[""] == ("network.ActorCritic", {})
    assert tree["policy"] == ("network.GaussianPolicy", {"log_std": (6,)})
    for net, out in (("policy.mu", 6), ("value_f", 1)):
        assert tree[net][0] == "network.MLP"
        assert [tree[f"{net}.layers.{i}"] for i in range(3)] == [
            ("torch.nn.modules.linear.Linear", {"weight": w, "bias": w[:1]}) for w in ((64, 14), (64, 64), (out, 64))]
    assert ac["module"]["modules"]["policy"]["modules"]["mu"]["attributes"]["activation"] == {"function": "torch.tanh"}
    tree = _lines(ica["module"])
    assert tree[""] == ("__main__.IcaNet", {"log_std": (6,)}) and tree["mu"][0] == "__main__.MLP"
    assert [tree[f"mu.layers.{i}"][1]["weight"] for i in range(3)] == [(64, 11), (64, 64), (6, 64)]
    assert set(tree) == {"", "mu", "mu.layers", "mu.layers.0", "mu.layers.1", "mu.layers.2"}
    assert ica["module"]["parameters"]["log_std"]["dtype"] == "float32"


def test_loaders_build_the_policies_from_any_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # DEFAULT_* resolve against the package, not the cwd
    prim, ind = A.primitive_skills(), A.independent_skills()
    assert (prim.n_skills, prim.n_joints, prim.act_dim) == (6, 8, 6) and ind.n_skills == 3
    assert abs(prim.log_std.abs().mean().item() - 0.59) < 0.01
    assert torch.equal(ind.log_std, torch.zeros(6))
    mean, log_std = prim(torch.zeros(5, 14))
    assert mean.shape == log_std.shape == (5, 6) and mean.dtype == torch.float32 and not mean.requires_grad
    assert torch.equal(log_std[3], prim.log_std)
    with pytest.raises(ValueError, match="one-hot"):
        ind(torch.zeros(2, 14))


def test_primitive_forward_is_the_tanh_mlp_of_the_file_tensors():
    mu = A.read(AC).modules["policy"].modules["mu"].modules["layers"].modules
    ws = [(mu[str(i)].parameters["weight"].numpy().astype(np.float64),
           mu[str(i)].parameters["bias"].numpy().astype(np.float64)) for i in range(3)]
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.5, (7, 17))
    onehot = np.eye(6)[rng.integers(0, 6, 7)]
    x = np.concatenate([obs[:, :8], onehot], 1)
    h = np.tanh(x @ ws[0][0].T + ws[0][1])
    h = np.tanh(h @ ws[1][0].T + ws[1][1])
    expected = h @ ws[2][0].T + ws[2][1]
    mean, _ = A.primitive_skills()(A.skill_input(obs, onehot))
    assert np.abs(expected).max() > 0.1  # the comparison is not between two near-zero vectors
    np.testing.assert_allclose(mean.numpy(), expected, atol=1e-5)


def test_independent_skills_barely_act_on_random_rollout_states():
    import gymnasium as gym

    env = gym.make("HalfCheetah-v5")
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    states = [obs]
    for _ in range(300):
        obs, *_ = env.step(env.action_space.sample())
        states.append(obs)
    env.close()
    states = np.array(states)
    assert np.ptp(states[:, :8], axis=0).min() > 0.05  # the joints did move
    policy = A.independent_skills()
    means = [policy(A.skill_input(states, np.eye(3)[k]))[0] for k in range(3)]
    peak = max(m.abs().max().item() for m in means)
    assert 0 < peak <= 0.0055, peak


def test_foreign_global_is_refused_before_it_runs(tmp_path):
    marker = tmp_path / "pwned"
    evil = tmp_path / "IcaNet.115.pt"
    evil.write_bytes(_legacy(pickle.dumps(_Payload(marker), protocol=2)))
    with pytest.raises(A.UnsafeCheckpointError, match=r"IcaNet\.115\.pt: refuses global (os|posix)\.system"):
        A.read(evil)
    with pytest.raises(A.UnsafeCheckpointError):
        A.inspect(evil)
    out = subprocess.run([sys.executable, "-m", "ist.authors", "inspect", str(evil)], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 2 and out.stdout == "" and len(out.stderr.strip().splitlines()) == 1
    assert "system" in out.stderr and "Traceback" not in out.stderr
    # The same payload through protocol 4 (STACK_GLOBAL, which names nothing statically) is refused too.
    evil.write_bytes(_legacy(pickle.dumps(_Payload(marker), protocol=4)))
    with pytest.raises(A.UnsafeCheckpointError, match="protocol 4"):
        A.read(evil)
    assert not marker.exists()
    # The foreign global as a file of its own: the real os.system pickled by name, no custom class needed.
    evil.write_bytes(_legacy(b"\x80\x02cos\nsystem\nX\x05\x00\x00\x00touch\x85R."))
    with pytest.raises(A.UnsafeCheckpointError, match=r"os\.system"):
        A.read(evil)


@pytest.mark.parametrize("payload, match", [
    # getattr is allowed only to fetch an activation from torch's function namespace.
    (b"\x80\x02c__builtin__\ngetattr\nctorch._C\n_VariableFunctions\nX\x04\x00\x00\x00load\x86R.", "getattr"),
    (b"\x80\x02c__builtin__\ngetattr\nccollections\nOrderedDict\nX\x08\x00\x00\x00__init__\x86R.", "getattr"),
    # BUILD on an allowed helper would patch it (e.g. its __defaults__) for later loads.
    (b"\x80\x02ctorch._utils\n_rebuild_tensor_v2\nN}X\x0c\x00\x00\x00__defaults__Ns\x86b.", "BUILD"),
    # INST instantiates a class by name (protocol 0); the legacy writer never uses it.
    (b"\x80\x02(itorch.nn.modules.linear\nLinear\n.", "opcode INST"),
    # A storage type called as a function.
    (b"\x80\x02ctorch\nFloatStorage\n)R.", "call of torch.FloatStorage"),
])
def test_opcode_tricks_with_allowed_names_are_refused(tmp_path, payload, match):
    f = tmp_path / "trick.pt"
    f.write_bytes(_legacy(payload))
    with pytest.raises(A.UnsafeCheckpointError, match=match):
        A.read(f)
    assert A._rebuild_tensor_v2.__defaults__ == (None,)


def test_changed_or_unknown_file_fails_verify(tmp_path):
    bad = tmp_path / "IcaNet.115.pt"
    blob = bytearray(ICA.read_bytes())
    blob[-3] ^= 1  # one byte of the last storage
    bad.write_bytes(bytes(blob))
    with pytest.raises(A.ChecksumError, match=A.KNOWN_SHA256["IcaNet.115.pt"]) as err:
        A.verify(bad)
    assert A.sha256(bad) in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(A.ChecksumError):
        A.independent_skills(bad)
    assert A.inspect(bad)["matches"] is False  # still readable: the change is inside a float
    other = tmp_path / "IcaNet.116.pt"
    shutil.copy(ICA, other)
    with pytest.raises(A.ChecksumError, match="not a known checkpoint"):
        A.verify(other)


def test_truncated_file_is_a_one_line_error(tmp_path):
    cut = tmp_path / "IcaNet.115.pt"
    cut.write_bytes(ICA.read_bytes()[:-10])
    with pytest.raises(A.CheckpointError, match=r"IcaNet\.115\.pt: storage .* elements on file") as err:
        A.read(cut)
    assert "\n" not in str(err.value)
    cut.write_bytes(ICA.read_bytes()[:1000])  # inside the object pickle
    with pytest.raises(A.CheckpointError, match="not a readable legacy torch checkpoint"):
        A.read(cut)


def test_cli_prints_the_tree_as_json_and_fails_cleanly_on_a_missing_path():
    out = subprocess.run([sys.executable, "-m", "ist.authors", "inspect", "data/authors/IcaNet.115.pt"], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["file"] == "IcaNet.115.pt" and doc["matches"] is True
    tree = _lines(doc["module"])
    assert tree["mu.layers.0"] == ("torch.nn.modules.linear.Linear", {"weight": (64, 11), "bias": (64,)})
    assert out.stdout.startswith('{\n "file"')  # indent 1
    out = subprocess.run([sys.executable, "-m", "ist.authors", "inspect", "data/authors/nope.pt"], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 2 and out.stdout == ""
    assert len(out.stderr.strip().splitlines()) == 1 and "nope.pt" in out.stderr, out.stderr
    assert A.main(["inspect", str(ICA), str(AC)]) == 0  # several paths: a list, callable in-process
