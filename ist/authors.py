"""A safe reader of the paper authors' two published torch checkpoints (see data/authors/PROVENANCE.md).

Both files are legacy (pre-1.6, not zip) torch pickles of whole ``nn.Module`` objects whose classes
(``network.ActorCritic``, ``__main__.IcaNet``) were never published. ``torch.load`` would import those
classes and could run any code, so this module parses the legacy layout itself: five pickles in a row
(magic number, protocol version, system info, the object with storages as persistent ids, the list of
storage keys), then each storage's raw bytes after an 8-byte little-endian element count. Every pickle
is first scanned opcode by opcode, and then unpickled with a restricted unpickler that turns the few
globals these files name into tensors, containers and plain :class:`ModuleRecord` objects; any other
global or opcode is refused by name before anything from the file is used.

``python -m ist.authors inspect PATH [PATH...]`` prints what a file holds as JSON.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import pickle
import pickletools
import sys
from collections import OrderedDict
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torch import nn

KNOWN_SHA256: dict[str, str] = {
    "ActorCritic.6000.pt": "e4c93f9e44904bc6111045bd4b6d0e19f26c84e73c3d8a9687e6d22a50c0d89a",
    "IcaNet.115.pt": "23bb2fb2f47d6d887de2c8a65dc98aaf18e46db06be3e76f4c225c6d1b675f01",
}
DATA_DIR = Path(__file__).resolve().parents[1] / "data" / "authors"
DEFAULT_PRIMITIVE = DATA_DIR / "ActorCritic.6000.pt"
DEFAULT_INDEPENDENT = DATA_DIR / "IcaNet.115.pt"
N_JOINTS = 8  # qpos[1:] of HalfCheetah: rootz, rooty and the six joint angles
ACT_DIM = 6

_MAGIC = 0x1950A86A20F9469CFC6C  # torch's legacy-format magic number
_LEGACY_PROTOCOL = 1001
_MAX_BYTES = 64 << 20  # the real files are tens of kB; refuse anything absurd before reading it
# Storage tags these files may name, with the little-endian element type their raw bytes must have.
_STORAGE_DTYPES = {f"torch.{k}": np.dtype(v) for k, v in {
    "FloatStorage": "<f4", "DoubleStorage": "<f8", "HalfStorage": "<f2", "LongStorage": "<i8",
    "IntStorage": "<i4", "ShortStorage": "<i2", "CharStorage": "i1", "ByteStorage": "u1", "BoolStorage": "?"}.items()}
# nn.Module classes the two files hold (read off them with pickletools.dis); each becomes a ModuleRecord.
MODULE_CLASSES = frozenset({
    "network.ActorCritic", "network.GaussianPolicy", "network.MLP", "__main__.IcaNet", "__main__.MLP",
    "torch.nn.modules.container.ModuleList", "torch.nn.modules.linear.Linear"})
_TORCH_NAMESPACE = "torch._C._VariableFunctions"  # what torch.tanh pickles as: getattr(namespace, "tanh")
_TORCH_FUNCTIONS = frozenset({"tanh", "relu", "sigmoid"})
# Opcodes of protocol <= 2 that build data or call an allowed global; INST, OBJ, EXT*, STACK_GLOBAL,
# text PERSID and the protocol 4/5 opcodes are refused: the legacy writer never emits them.
_OPCODES = frozenset("""PROTO STOP MARK POP POP_MARK DUP NONE NEWTRUE NEWFALSE BININT BININT1 BININT2 LONG1
    BINFLOAT BINUNICODE SHORT_BINBYTES BINBYTES EMPTY_TUPLE TUPLE TUPLE1 TUPLE2 TUPLE3 EMPTY_LIST APPEND
    APPENDS LIST EMPTY_DICT DICT SETITEM SETITEMS BINGET LONG_BINGET BINPUT LONG_BINPUT GLOBAL REDUCE BUILD
    NEWOBJ BINPERSID""".split())


class CheckpointError(ValueError):
    """A file that is not a readable checkpoint of the expected kind; the message is one line."""


class UnsafeCheckpointError(CheckpointError):
    """The file names a global or uses an opcode outside the allow-list; nothing of it was used."""


class ChecksumError(CheckpointError):
    """The file's sha256 is not the published one (or the file name is not a known checkpoint)."""


class TorchFunction:
    """A torch function a module kept as an attribute (e.g. ``activation = torch.tanh``), by name only."""

    __slots__ = ("name",)

    def __init__(self, name: str) -> None:
        self.name = name

    def __setstate__(self, state: object) -> None:
        raise UnsafeCheckpointError(f"refuses BUILD on {self.name}")

    def __repr__(self) -> str:
        return f"TorchFunction({self.name!r})"


class ModuleRecord:
    """What a file says about one ``nn.Module``: its class's qualified name and its pickled ``__dict__``."""

    qualname = "?"  # set on the per-class subclass the unpickler makes
    source_file: str | None = None  # the file the authors' class was defined in, as the pickle records it

    def __setstate__(self, state: object) -> None:
        # BUILD lands here, never in a real class; a record is built once, from a dict of named fields.
        if getattr(self, "state", None) is not None:
            raise UnsafeCheckpointError(f"refuses a second BUILD of {self.qualname}")
        if not isinstance(state, dict) or not all(isinstance(k, str) for k in state):
            raise CheckpointError(f"{self.qualname} state is not a dict of named fields")
        self.state: dict[str, Any] = dict(state)

    def _field(self, key: str) -> dict[str, Any]:
        value = self.state.get(key, {})
        return dict(value) if isinstance(value, dict) else {}

    @property
    def parameters(self) -> dict[str, torch.Tensor | None]:
        return self._field("_parameters")

    @property
    def buffers(self) -> dict[str, torch.Tensor | None]:
        return self._field("_buffers")

    @property
    def modules(self) -> dict[str, ModuleRecord]:
        return self._field("_modules")

    @property
    def attributes(self) -> dict[str, Any]:
        """The other fields (``training``, ``in_features``, ``activation`` ...), hooks left out."""
        return {k: v for k, v in self.state.items()
                if k not in ("_parameters", "_buffers", "_modules") and not (k.startswith("_") and "hooks" in k)}

    def __repr__(self) -> str:
        return f"ModuleRecord({self.qualname!r}, modules={list(self.modules)}, parameters={list(self.parameters)})"


class _Tag:
    """A harmless stand-in for an allowed global (a storage type, torch's function namespace, a helper)."""

    __slots__ = ("qualname", "fn", "dtype")

    def __init__(self, qualname: str, fn: Callable[..., Any] | None = None, dtype: np.dtype | None = None) -> None:
        self.qualname, self.fn, self.dtype = qualname, fn, dtype

    def __call__(self, *args: Any) -> Any:
        if self.fn is None:
            raise UnsafeCheckpointError(f"refuses a call of {self.qualname}")
        return self.fn(*args)

    def __setstate__(self, state: object) -> None:  # a BUILD on a helper could otherwise patch it
        raise UnsafeCheckpointError(f"refuses BUILD on {self.qualname}")


class _StorageRef:
    """A storage named by the object pickle; its bytes come after the pickles and are read later."""

    __slots__ = ("key", "dtype", "numel")

    def __init__(self, key: str, dtype: np.dtype, numel: int) -> None:
        self.key, self.dtype, self.numel = key, dtype, numel

    def __setstate__(self, state: object) -> None:
        raise UnsafeCheckpointError("refuses BUILD on a storage")


class _TensorRef:
    """A strided view of a storage, turned into a tensor once the storages are read."""

    __slots__ = ("storage", "offset", "size", "stride")

    def __init__(self, storage: _StorageRef, offset: int, size: tuple[int, ...], stride: tuple[int, ...]) -> None:
        self.storage, self.offset, self.size, self.stride = storage, offset, size, stride

    def __setstate__(self, state: object) -> None:
        raise UnsafeCheckpointError("refuses BUILD on a tensor")

    def build(self, storages: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.as_strided(storages[self.storage.key], self.size, self.stride, self.offset).clone()


def _ints(value: object, what: str) -> tuple[int, ...]:
    if not isinstance(value, tuple) or not all(type(v) is int and v >= 0 for v in value):
        raise CheckpointError(f"tensor {what} is not a tuple of non-negative ints: {value!r}")
    return value


def _no_hooks(hooks: object) -> None:
    if not isinstance(hooks, dict) or hooks:
        raise UnsafeCheckpointError("refuses a tensor with backward hooks")


def _rebuild_tensor_v2(storage: object, offset: object, size: object, stride: object, requires_grad: object,
                       hooks: object, metadata: object = None) -> _TensorRef:
    """Our stand-in for torch._utils._rebuild_tensor_v2: checks the view fits its storage, builds nothing yet."""
    if not isinstance(storage, _StorageRef) or type(offset) is not int or offset < 0:
        raise CheckpointError("a tensor names no storage or a negative offset")
    size, stride = _ints(size, "size"), _ints(stride, "stride")
    _no_hooks(hooks)
    if len(size) != len(stride) or metadata is not None or not isinstance(requires_grad, bool):
        raise CheckpointError(f"tensor view {size} / {stride} / metadata {metadata!r} is not plain")
    if all(size) and offset + sum((n - 1) * s for n, s in zip(size, stride, strict=True)) >= storage.numel:
        raise CheckpointError(f"tensor view {size} / {stride} at {offset} runs past its storage of {storage.numel}")
    return _TensorRef(storage, offset, size, stride)


def _rebuild_parameter(data: object, requires_grad: object, hooks: object) -> _TensorRef:
    """Our stand-in for torch._utils._rebuild_parameter: a parameter is read as its plain tensor."""
    if not isinstance(data, _TensorRef) or not isinstance(requires_grad, bool):
        raise CheckpointError("a parameter wraps no tensor")
    _no_hooks(hooks)
    return data


def _ordered_dict() -> OrderedDict:
    return OrderedDict()  # items arrive by SETITEMS; no arguments, so no iterator of foreign objects


def _torch_function(namespace: object, name: object) -> TorchFunction:
    """Our getattr: only ``getattr(torch._C._VariableFunctions, <activation>)``, as torch pickles torch.tanh."""
    if not (isinstance(namespace, _Tag) and namespace.qualname == _TORCH_NAMESPACE and name in _TORCH_FUNCTIONS):
        what = getattr(namespace, "qualname", type(namespace).__name__)
        raise UnsafeCheckpointError(f"refuses getattr({what}, {name!r}) (only torch.{'/'.join(sorted(_TORCH_FUNCTIONS))})")
    return TorchFunction(f"torch.{name}")


_HELPERS: dict[str, Callable[..., Any] | None] = {
    "torch._utils._rebuild_tensor_v2": _rebuild_tensor_v2, "torch._utils._rebuild_parameter": _rebuild_parameter,
    "collections.OrderedDict": _ordered_dict, "__builtin__.getattr": _torch_function,
    "builtins.getattr": _torch_function, _TORCH_NAMESPACE: None}
ALLOWED_GLOBALS = frozenset(_HELPERS) | frozenset(_STORAGE_DTYPES) | MODULE_CLASSES


def _refuse_global(qualname: str) -> UnsafeCheckpointError:
    return UnsafeCheckpointError(f"refuses global {qualname} (not a tensor, container or module record)")


def _scan(blob: bytes, start: int, globals_ok: bool) -> int:
    """Walk one pickle's opcodes without running it: refuse foreign opcodes and globals; return its end."""
    stream = io.BytesIO(blob)
    stream.seek(start)
    for op, arg, _pos in pickletools.genops(stream):
        if op.name == "GLOBAL":
            qualname = str(arg).replace(" ", ".", 1)
            if not globals_ok or qualname not in ALLOWED_GLOBALS:
                raise _refuse_global(qualname)
        elif op.name == "PROTO" and arg > 2:
            raise UnsafeCheckpointError(f"refuses pickle protocol {arg} (the legacy format writes protocol 2)")
        elif op.name not in _OPCODES or (op.name == "BINPERSID" and not globals_ok):
            raise UnsafeCheckpointError(f"refuses opcode {op.name} (not in a legacy torch checkpoint)")
    return stream.tell()


class _Unpickler(pickle.Unpickler):
    """Resolves only allow-listed globals, each to our own stand-in; storages become _StorageRefs."""

    def __init__(self, blob: bytes, start: int, end: int) -> None:
        # fix_imports=False: find_class sees the names exactly as the file records them.
        super().__init__(io.BytesIO(blob[start:end]), fix_imports=False)
        self.records: dict[str, type[ModuleRecord]] = {}
        self.storages: dict[str, _StorageRef] = {}

    def find_class(self, module: str, name: str) -> Any:
        qualname = f"{module}.{name}"
        if qualname in MODULE_CLASSES:  # a fresh record class per file, so nothing leaks between loads
            return self.records.setdefault(qualname, type(name, (ModuleRecord,), {"qualname": qualname}))
        if qualname in _STORAGE_DTYPES:
            return _Tag(qualname, dtype=_STORAGE_DTYPES[qualname])
        if qualname in _HELPERS:
            return _Tag(qualname, _HELPERS[qualname])
        raise _refuse_global(qualname)

    def persistent_load(self, pid: Any) -> Any:
        if isinstance(pid, tuple) and len(pid) == 4 and pid[0] == "module":
            cls, source_file = pid[1], pid[2]
            if not (isinstance(cls, type) and cls in self.records.values()):
                raise UnsafeCheckpointError(f"refuses module id naming {cls!r}")
            cls.source_file = source_file if isinstance(source_file, str) else None
            return cls  # the source text the writer may have saved in pid[3] is never looked at
        if isinstance(pid, tuple) and len(pid) == 6 and pid[0] == "storage":
            _, tag, key, _location, numel, view = pid
            if not (isinstance(tag, _Tag) and tag.dtype is not None and isinstance(key, str)
                    and type(numel) is int and numel >= 0 and view is None):
                raise CheckpointError(f"storage id {pid[2:]!r} is not a plain storage (views are not supported)")
            ref = self.storages.setdefault(key, _StorageRef(key, tag.dtype, numel))
            if (ref.dtype, ref.numel) != (tag.dtype, numel):
                raise CheckpointError(f"storage {key} is named with two types or sizes")
            return ref
        raise UnsafeCheckpointError(f"refuses persistent id {str(pid)[:60]!r}")


def _resolve(obj: Any, storages: dict[str, torch.Tensor], memo: dict[int, Any]) -> Any:
    """Replace tensor stand-ins by tensors throughout the tree; refuse anything that is not plain data."""
    if id(obj) in memo:
        return memo[id(obj)]
    if isinstance(obj, _TensorRef):
        out = obj.build(storages)
    elif isinstance(obj, (ModuleRecord, dict, list)):
        memo[id(obj)] = obj  # before recursing, so shared or cyclic references end
        fields = getattr(obj, "state", None) if isinstance(obj, ModuleRecord) else obj
        if fields is None:
            raise CheckpointError(f"{obj.qualname} was never built")
        for k in range(len(fields)) if isinstance(fields, list) else list(fields):
            fields[k] = _resolve(fields[k], storages, memo)
        return obj
    elif isinstance(obj, tuple):
        out = tuple(_resolve(v, storages, memo) for v in obj)
    elif obj is None or isinstance(obj, (bool, int, float, str, bytes, TorchFunction)):
        out = obj
    else:  # a bare storage, helper or class left in the tree
        raise CheckpointError(f"holds a {type(obj).__name__} ({getattr(obj, 'qualname', '')}) outside a tensor")
    memo[id(obj)] = out
    return out


def _unpickle(blob: bytes, start: int, end: int) -> tuple[Any, _Unpickler]:
    unpickler = _Unpickler(blob, start, end)
    return unpickler.load(), unpickler


def read(path: str | Path) -> ModuleRecord:
    """The module tree a legacy torch checkpoint holds, as ModuleRecords with float tensors; runs no code of it.

    Raises UnsafeCheckpointError (naming the global or opcode) for anything outside the allow-list, and
    CheckpointError for a file that is not a legacy checkpoint of a module.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint file (the shipped ones are in {DATA_DIR})")
    if path.stat().st_size > _MAX_BYTES:
        raise CheckpointError(f"{path.name}: {path.stat().st_size} bytes is far too large for these checkpoints")
    blob = path.read_bytes()
    try:
        bounds, start = [], 0
        for i in range(5):  # scan all five pickles before unpickling any of them
            end = _scan(blob, start, globals_ok=i == 3)
            bounds.append((start, end))
            start = end
        magic, protocol, info = (_unpickle(blob, *bounds[i])[0] for i in range(3))
        if magic != _MAGIC or protocol != _LEGACY_PROTOCOL or not isinstance(info, dict):
            raise CheckpointError("is not a legacy torch checkpoint (wrong magic number or protocol)")
        if info.get("little_endian") is not True:
            raise CheckpointError("was written big-endian, which this reader does not support")
        root, unpickler = _unpickle(blob, *bounds[3])
        keys = _unpickle(blob, *bounds[4])[0]
        if not (isinstance(keys, list) and len(set(keys)) == len(keys) and set(keys) == set(unpickler.storages)):
            raise CheckpointError("its storage key list does not match the storages its object names")
        storages = {}
        for key in keys:  # raw bytes, in key-list order, each after an int64 element count
            ref = unpickler.storages[key]
            count = int.from_bytes(blob[start:start + 8], "little")
            nbytes = count * ref.dtype.itemsize
            if count != ref.numel or start + 8 + nbytes > len(blob):
                raise CheckpointError(f"storage {key}: {count} elements on file, {ref.numel} "
                                      f"{ref.dtype} expected, {len(blob) - start - 8} bytes left")
            storages[key] = torch.from_numpy(np.frombuffer(blob, ref.dtype, count, start + 8).copy())
            start += 8 + nbytes
        if start != len(blob):
            raise CheckpointError(f"has {len(blob) - start} bytes after its last storage")
        root = _resolve(root, storages, {})
    except CheckpointError as err:
        raise type(err)(f"{path.name}: {err}") from None
    except Exception as err:  # the unpickler may raise anything on a malformed file
        raise CheckpointError(f"{path.name}: not a readable legacy torch checkpoint ({type(err).__name__}: "
                              f"{str(err).splitlines()[0] if str(err) else ''})") from None
    if not isinstance(root, ModuleRecord):
        raise CheckpointError(f"{path.name}: holds a {type(root).__name__}, not a whole module")
    return root


def sha256(path: str | Path) -> str:
    """The file's sha256, hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def verify(path: str | Path) -> str:
    """Check the file against the published sha256 of its name (KNOWN_SHA256); return the hash."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint file (the shipped ones are in {DATA_DIR})")
    digest, expected = sha256(path), KNOWN_SHA256.get(path.name)
    if expected is None:
        raise ChecksumError(f"{path}: sha256 {digest}, but {path.name} is not a known checkpoint "
                            f"(expected one of {', '.join(KNOWN_SHA256)})")
    if digest != expected:
        raise ChecksumError(f"{path}: sha256 {digest} is not the published {expected}; "
                            f"copy the file again from the source in {DATA_DIR / 'PROVENANCE.md'}")
    return digest


def _tensor_info(t: object) -> Any:
    return None if t is None else {"shape": list(t.shape), "dtype": str(t.dtype).removeprefix("torch.")}


def _plain(v: Any) -> Any:
    if v is None or isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, TorchFunction):
        return {"function": v.name}
    if isinstance(v, torch.Tensor):
        return _tensor_info(v)
    return {"type": type(v).__name__}


def _tree(rec: ModuleRecord) -> dict[str, Any]:
    return {"class": rec.qualname, "source_file": rec.source_file,
            "attributes": {k: _plain(v) for k, v in rec.attributes.items()},
            "parameters": {k: _tensor_info(v) for k, v in rec.parameters.items()},
            "buffers": {k: _tensor_info(v) for k, v in rec.buffers.items()},
            "modules": {k: _tree(v) for k, v in rec.modules.items()}}


def inspect(path: str | Path) -> dict[str, Any]:
    """JSON-ready summary: file name, sha256 (and whether it is the published one), and the module tree."""
    path = Path(path)
    root = read(path)
    digest, expected = sha256(path), KNOWN_SHA256.get(path.name)
    return {"file": path.name, "sha256": digest, "expected_sha256": expected, "matches": digest == expected,
            "module": _tree(root)}


class AuthorsPolicy(nn.Module):
    """A Gaussian skill policy rebuilt from the authors' tensors: a tanh MLP mean and a state-free log_std.

    Input x is (B, 8 + n_skills): the 8 joint positions qpos[1:] (the first 8 floats of a HalfCheetah-v5
    observation) then the skill's one-hot. ``forward`` returns (mean, log_std), both (B, 6).
    """

    n_joints = N_JOINTS
    act_dim = ACT_DIM

    def __init__(self, layers: list[tuple[torch.Tensor, torch.Tensor]], log_std: torch.Tensor, name: str) -> None:
        super().__init__()
        self.name = name
        self.layers = nn.ModuleList()
        for weight, bias in layers:
            linear = nn.Linear(weight.shape[1], weight.shape[0])
            linear.weight.data.copy_(weight)
            linear.bias.data.copy_(bias)
            self.layers.append(linear)
        self.requires_grad_(False)  # published weights: read, never trained here
        self.register_buffer("log_std", log_std.detach().float().clone())
        self.n_skills = self.layers[0].in_features - N_JOINTS

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if x.shape[-1] != N_JOINTS + self.n_skills:
            raise ValueError(f"{self.name} takes 8 joint positions + a {self.n_skills}-way one-hot, not {x.shape[-1]}")
        for i, layer in enumerate(self.layers):  # as the authors' MLP: tanh after every layer but the last
            x = layer(x)
            if i < len(self.layers) - 1:
                x = torch.tanh(x)
        return x, self.log_std.expand_as(x)


def skill_input(obs: np.ndarray, skill_onehot: np.ndarray) -> torch.Tensor:
    """(B, 8 + n) float32 policy input from HalfCheetah-v5 observations (B, 17) and one-hots ((n,) or (B, n))."""
    obs = np.atleast_2d(np.asarray(obs, np.float32))
    onehot = np.broadcast_to(np.asarray(skill_onehot, np.float32), (len(obs), np.shape(skill_onehot)[-1]))
    return torch.from_numpy(np.concatenate([obs[:, :N_JOINTS], onehot], axis=1))


def _expect(rec: object, qualname: str, where: str) -> ModuleRecord:
    if not isinstance(rec, ModuleRecord) or rec.qualname != qualname:
        raise CheckpointError(f"{where} is {getattr(rec, 'qualname', rec)!r}, not the {qualname} this loader reads")
    return rec


def _policy(mu: ModuleRecord, log_std: object, n_skills: int, name: str) -> AuthorsPolicy:
    """Check the MLP record is the tanh MLP the loaders assume, layer by layer, and build the policy."""
    attrs = mu.attributes
    act = attrs.get("activation")
    if not isinstance(act, TorchFunction) or act.name != "torch.tanh" or attrs.get("output_activation") is not None \
            or attrs.get("output_squeeze") is not False:
        raise CheckpointError(f"{name}: mu is not a tanh MLP without output activation ({attrs})")
    linears = _expect(mu.modules.get("layers"), "torch.nn.modules.container.ModuleList", f"{name}: mu.layers").modules
    if list(linears) != [str(i) for i in range(len(linears))]:  # ModuleList runs its children in this order
        raise CheckpointError(f"{name}: mu.layers are named {list(linears)}, not 0..n-1")
    layers, width = [], N_JOINTS + n_skills
    for key, lin in linears.items():
        lin = _expect(lin, "torch.nn.modules.linear.Linear", f"{name}: mu.layers.{key}")
        w, b = lin.parameters.get("weight"), lin.parameters.get("bias")
        if w is None or b is None or w.shape != (lin.attributes.get("out_features"), width) or b.shape != w.shape[:1]:
            raise CheckpointError(f"{name}: mu.layers.{key} is not a Linear from {width} features with a bias")
        layers.append((w.float(), b.float()))
        width = w.shape[0]
    if width != ACT_DIM or not isinstance(log_std, torch.Tensor) or log_std.shape != (ACT_DIM,):
        raise CheckpointError(f"{name}: mu ends in {width} outputs, log_std is {getattr(log_std, 'shape', None)}")
    return AuthorsPolicy(layers, log_std, name)


def primitive_skills(path: str | Path = DEFAULT_PRIMITIVE) -> AuthorsPolicy:
    """The six primitive skills of ActorCritic.6000.pt (policy.mu 14 -> 64 -> 64 -> 6, policy.log_std)."""
    verify(path)
    root = _expect(read(path), "network.ActorCritic", Path(path).name)
    policy = _expect(root.modules.get("policy"), "network.GaussianPolicy", f"{Path(path).name}: policy")
    mu = _expect(policy.modules.get("mu"), "network.MLP", f"{Path(path).name}: policy.mu")
    return _policy(mu, policy.parameters.get("log_std"), 6, Path(path).name)


def independent_skills(path: str | Path = DEFAULT_INDEPENDENT) -> AuthorsPolicy:
    """The three independent skills of IcaNet.115.pt (mu 11 -> 64 -> 64 -> 6, log_std of zeros)."""
    verify(path)
    root = _expect(read(path), "__main__.IcaNet", Path(path).name)
    mu = _expect(root.modules.get("mu"), "__main__.MLP", f"{Path(path).name}: mu")
    return _policy(mu, root.parameters.get("log_std"), 3, Path(path).name)


# --------------------------------------------------------------------------- the skills in the pipeline

SOURCE_OBS_DIM = 17  # HalfCheetah-v5's observation, the first 17 floats of every target env's


class JointsActor(nn.Module):
    """An :class:`AuthorsPolicy` on the project's skill input ``[source obs (17), one-hot]``: it reads obs[:8]."""

    def __init__(self, policy: AuthorsPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.policy(torch.cat([x[..., :N_JOINTS], x[..., SOURCE_OBS_DIM:]], dim=-1))


class ImportedSkills:
    """The authors' primitive skills behind the interface the pipeline uses for DIAYN's (``ist.diayn.load_skills``).

    ``actor(x)`` gives the Gaussian's (mean, log_std) on ``[obs (17), one-hot]``; ``act`` samples it
    (``mean + std * noise``, from the object's own generator) or gives the mean, **unbounded**: the
    authors' policy had no squashing (the simulator clamps a control to [-1, 1]; the transfer's
    composition clips). ``squash = False`` says so to the code that would apply DIAYN's tanh.
    """

    squash = False

    def __init__(self, policy: AuthorsPolicy, seed: int = 0) -> None:
        self.actor = JointsActor(policy).eval()
        self.n_skills, self.act_dim = policy.n_skills, policy.act_dim
        self.device = torch.device("cpu")
        self.generator = torch.Generator().manual_seed(int(seed))

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Action(s) for ``[obs, one-hot]`` rows, shape (act_dim,) or (B, act_dim), float32, unbounded."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        single = o.dim() == 1
        mean, log_std = self.actor(o.unsqueeze(0) if single else o)
        a = mean if deterministic else mean + log_std.exp() * torch.randn(mean.shape, generator=self.generator)
        a = a.numpy()
        return a[0] if single else a


def policy_record(path: str | Path = DEFAULT_PRIMITIVE) -> dict[str, Any]:
    """What ``data/diayn/policy.pt`` holds when ``pretrain.source: authors``: the skills' tensors and provenance.

    Plain tensors and numbers (it loads with ``weights_only=True``); :func:`load_record` rebuilds the skills.
    """
    policy = primitive_skills(path)
    return {"source": "authors", "file": Path(path).name, "sha256": sha256(path), "n_skills": policy.n_skills,
            "act_dim": policy.act_dim, "layers": [[lin.weight.detach().clone(), lin.bias.detach().clone()]
                                                  for lin in policy.layers],
            "log_std": policy.log_std.clone()}


def load_record(d: dict[str, Any], seed: int = 0) -> ImportedSkills:
    """The :class:`ImportedSkills` of a :func:`policy_record` (its sha256 is the published file's)."""
    if d.get("sha256") != KNOWN_SHA256.get(d.get("file", "")):
        raise CheckpointError(f"policy.pt names {d.get('file')!r} with sha256 {d.get('sha256')}, not a published "
                              "checkpoint's: rerun the pretrain stage with pretrain.source: authors")
    policy = AuthorsPolicy([(w, b) for w, b in d["layers"]], d["log_std"], d["file"])
    return ImportedSkills(policy, seed=seed)


def main(argv: list[str] | None = None) -> int:
    """``inspect PATH [PATH...]``: print each file's summary as JSON (a list for several); 2 on any error."""
    parser = argparse.ArgumentParser(prog="ist.authors", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("inspect", help="print what a checkpoint holds as JSON").add_argument("paths", nargs="+")
    args = parser.parse_args(argv)
    try:
        found = [inspect(p) for p in args.paths]
    except (OSError, CheckpointError) as err:
        print(f"ist.authors: {str(err).splitlines()[0] if str(err) else type(err).__name__}", file=sys.stderr)
        return 2
    print(json.dumps(found[0] if len(found) == 1 else found, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
