"""A flight policy as an ONNX model and back, without the ``onnx`` package: the few protobuf
messages an MLP needs are written and read here (``onnx.proto``'s field numbers).

``to_onnx(policy)`` gives a model with one input ``obs`` (float32 ``[batch, obs_dim]``, the
normalised observation of Eq. 13) and one output ``action`` (float32 ``[batch, act_dim]``, the
mean action in [0, 1]): per layer ``Gemm`` (``transB = 1``, W as the file holds it) and the
layer's activation, then ``(tanh + 1) * 0.5`` as the controller computes it. ``from_onnx``
reads such an MLP (``Gemm``/``MatMul`` + ``Add`` layers, ``Relu``/``Tanh`` between, a final
``Tanh`` with or without the ``(y + 1) / 2``) back into ``(W, b)`` layers for
``Policy.from_layers``.
"""
from __future__ import annotations

import struct

import numpy as np

#: ONNX's opset and IR version the export declares.
OPSET = 17
IR_VERSION = 8
_FLOAT = 1  # TensorProto.FLOAT


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _key(field: int, wire: int) -> bytes:
    return _varint((field << 3) | wire)


def _bytes(field: int, data: bytes) -> bytes:
    return _key(field, 2) + _varint(len(data)) + data


def _str(field: int, s: str) -> bytes:
    return _bytes(field, s.encode())


def _int(field: int, n: int) -> bytes:
    return _key(field, 0) + _varint(n)


def _tensor(name: str, a: np.ndarray) -> bytes:
    a = np.ascontiguousarray(a, dtype="<f4")
    dims = b"".join(_int(1, d) for d in a.shape)
    return dims + _int(2, _FLOAT) + _str(8, name) + _bytes(9, a.tobytes())


def _value_info(name: str, width: int) -> bytes:
    dims = _bytes(1, _str(2, "batch")) + _bytes(1, _int(1, width))
    tensor = _int(1, _FLOAT) + _bytes(2, dims)
    return _str(1, name) + _bytes(2, _bytes(1, tensor))


def _node(op: str, inputs, outputs, name: str, attrs: bytes = b"") -> bytes:
    body = b"".join(_str(1, i) for i in inputs) + b"".join(_str(2, o) for o in outputs)
    return body + _str(3, name) + _str(4, op) + attrs


def _int_attr(name: str, value: int) -> bytes:
    return _bytes(5, _str(1, name) + _int(3, value) + _int(20, 2))  # AttributeProto.INT


def to_onnx(policy) -> bytes:
    """The ONNX model of ``policy`` (a ``ttfs.Policy``)."""
    nodes, inits = [], []
    x = "obs"
    n = len(policy.layers)
    for i, (w, b, act) in enumerate(policy.layers):
        inits += [_tensor(f"W{i}", w), _tensor(f"b{i}", b)]
        z = f"z{i}"
        nodes.append(_node("Gemm", [x, f"W{i}", f"b{i}"], [z], f"gemm{i}", _int_attr("transB", 1)))
        op = {"relu": "Relu", "tanh": "Tanh", "identity": "Identity"}[act]
        h = f"h{i}"
        nodes.append(_node(op, [z], [h], f"act{i}"))
        x = h
        if i + 1 == n and act != "tanh":
            raise ValueError(f"the last layer's activation is {act}; a flight policy ends in tanh")
    inits += [_tensor("one", np.array([1.0])), _tensor("half", np.array([0.5]))]
    nodes.append(_node("Add", [x, "one"], ["shifted"], "shift"))
    nodes.append(_node("Mul", ["shifted", "half"], ["action"], "scale"))
    obs_dim = policy.layers[0][0].shape[1]
    act_dim = policy.layers[-1][0].shape[0]
    graph = (
        b"".join(_bytes(1, nd) for nd in nodes)
        + _str(2, f"ttfs {policy.role} policy {policy.hash:08x}")
        + b"".join(_bytes(5, t) for t in inits)
        + _bytes(11, _value_info("obs", obs_dim))
        + _bytes(12, _value_info("action", act_dim))
    )
    opset = _str(1, "") + _int(2, OPSET)
    return _int(1, IR_VERSION) + _str(2, "ttfs") + _bytes(7, graph) + _bytes(8, opset)


def _fields(data: bytes):
    """(field, wire type, value) of each field of one protobuf message."""
    i = 0
    while i < len(data):
        key, i = _read_varint(data, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            v, i = _read_varint(data, i)
        elif wire == 2:
            n, i = _read_varint(data, i)
            v, i = data[i : i + n], i + n
        elif wire == 5:
            v, i = data[i : i + 4], i + 4
        elif wire == 1:
            v, i = data[i : i + 8], i + 8
        else:
            raise ValueError(f"protobuf wire type {wire} is not one an ONNX MLP uses")
        yield field, wire, v


def _read_varint(data: bytes, i: int):
    n, shift = 0, 0
    while True:
        b = data[i]
        i += 1
        n |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return n, i


def _read_tensor(data: bytes):
    dims, name, raw, floats, dtype = [], "", None, [], None
    for f, w, v in _fields(data):
        if f == 1:
            if w == 2:  # packed dims
                j = 0
                while j < len(v):
                    d, j = _read_varint(v, j)
                    dims.append(d)
            else:
                dims.append(v)
        elif f == 2:
            dtype = v
        elif f == 8:
            name = v.decode()
        elif f == 9:
            raw = v
        elif f == 4:
            floats += list(struct.unpack(f"<{len(v) // 4}f", v)) if w == 2 else [struct.unpack("<f", v)[0]]
    if dtype != _FLOAT:
        raise ValueError(f"initializer {name!r} has ONNX data type {dtype}; an MLP's are float32 (1)")
    a = np.frombuffer(raw, dtype="<f4") if raw is not None else np.array(floats, dtype=np.float32)
    return name, a.reshape(dims).astype(np.float32)


def from_onnx(data: bytes):
    """The ``(W [out, in], b [out])`` layers and hidden activation of an ONNX MLP."""
    graph = next((v for f, _, v in _fields(data) if f == 7), None)
    if graph is None:
        raise ValueError("not an ONNX model: it has no graph")
    inits, nodes = {}, []
    for f, _, v in _fields(graph):
        if f == 5:
            name, a = _read_tensor(v)
            inits[name] = a
        elif f == 1:
            node = {"in": [], "op": "", "attrs": {}}
            for nf, _, nv in _fields(v):
                if nf == 1:
                    node["in"].append(nv.decode())
                elif nf == 4:
                    node["op"] = nv.decode()
                elif nf == 5:
                    attr = dict((af, av) for af, _, av in _fields(nv))
                    node["attrs"][attr.get(1, b"").decode()] = attr.get(3, 0)
            nodes.append(node)
    layers, activations, pending = [], [], None
    for node in nodes:
        op = node["op"]
        if op in ("Gemm", "MatMul"):
            w = next((inits[i] for i in node["in"] if i in inits and inits[i].ndim == 2), None)
            if w is None:
                raise ValueError(f"{op} node without a weight initializer: not a plain MLP")
            if op == "MatMul" or not node["attrs"].get("transB", 0):
                w = w.T
            b = next((inits[i] for i in node["in"][2:] if i in inits), None)
            pending = [np.ascontiguousarray(w), b]
            layers.append(pending)
        elif op == "Add" and pending is not None and pending[1] is None:
            pending[1] = next(inits[i] for i in node["in"] if i in inits).reshape(-1)
        elif op in ("Relu", "Tanh"):
            activations.append(op.lower())
            pending = None
        elif op in ("Add", "Mul", "Identity"):
            continue
        else:
            raise ValueError(f"ONNX op {op} is not part of an MLP a flight policy holds")
    if not layers or len(activations) < len(layers) or activations[len(layers) - 1] != "tanh":
        raise ValueError("the ONNX model is not an MLP ending in tanh (a flight policy's shape)")
    hidden = set(activations[: len(layers) - 1])
    if len(hidden) > 1:
        raise ValueError(f"hidden activations {sorted(hidden)}: a flight policy uses one")
    out = []
    for w, b in layers:
        out.append((w.astype(np.float32), (np.zeros(w.shape[0]) if b is None else b).astype(np.float32)))
    return out, (hidden.pop() if hidden else "relu")
