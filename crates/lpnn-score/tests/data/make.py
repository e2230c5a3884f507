"""Writes the small ONNX models the scorer's error tests load (run with the trainer's venv):

    models/train/.venv/bin/python crates/lpnn-score/tests/data/make.py
"""
import os
import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

here = os.path.dirname(os.path.abspath(__file__))


def model(width, layout, version):
    w = numpy_helper.from_array(np.ones((width, 1), np.float32), "w")
    g = helper.make_graph(
        [helper.make_node("MatMul", ["features", "w"], ["score"])],
        "test",
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, "N", width])],
        [helper.make_tensor_value_info("score", TensorProto.FLOAT, [1, "N", 1])],
        [w],
    )
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    for k, v in {"lpnn.feature_layout": layout, "lpnn.feature_layout_version": version}.items():
        e = m.metadata_props.add()
        e.key, e.value = k, v
    onnx.checker.check_model(m)
    return m.SerializeToString()


def neighbor_model(nb_type):
    """Inputs features, positions, neighbors [1, N, 6]; score = the index of each candidate's
    nearest neighbour (int64), or, with float neighbours, a model the scorer refuses."""
    ins = [
        helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, "N", 30]),
        helper.make_tensor_value_info("positions", TensorProto.FLOAT, [1, "N", 3]),
        helper.make_tensor_value_info("neighbors", nb_type, [1, "N", 6]),
    ]
    k0 = numpy_helper.from_array(np.asarray([0], np.int64), "k0")
    nodes = [
        helper.make_node("Gather", ["neighbors", "k0"], ["first"], axis=2),
        helper.make_node("Cast", ["first"], ["score"], to=TensorProto.FLOAT),
    ]
    g = helper.make_graph(nodes, "test", ins,
                          [helper.make_tensor_value_info("score", TensorProto.FLOAT, [1, "N", 1])], [k0])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    for k, v in {"lpnn.feature_layout": "lpnn-unity-30", "lpnn.feature_layout_version": "1"}.items():
        e = m.metadata_props.add()
        e.key, e.value = k, v
    onnx.checker.check_model(m)
    return m.SerializeToString()


for name, nb_type in {"first_neighbor.onnx": TensorProto.INT64, "float_neighbors.onnx": TensorProto.FLOAT}.items():
    with open(os.path.join(here, name), "wb") as f:
        f.write(neighbor_model(nb_type))

for name, args in {
    "wrong_width.onnx": (29, "lpnn-unity-30", "1"),
    "wrong_layout.onnx": (30, "lpnn-unity-30", "2"),
    "sum.onnx": (30, "lpnn-unity-30", "1"),
}.items():
    with open(os.path.join(here, name), "wb") as f:
        f.write(args and model(*args))
