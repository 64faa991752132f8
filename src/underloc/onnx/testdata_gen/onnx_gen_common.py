"""Helpers shared by the ONNX test-model generators (make_test_models.py, make_sam2_models.py):
a Constant node and an atomic save of a checked opset-17 / IR-8 model under the output folder
given as the script's first argument."""
import os
import sys

import numpy as np
import onnx
from onnx import helper, numpy_helper

OUT = sys.argv[1]


def const(name, array):
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(np.asarray(array), name + "_v"))


def save(rel, nodes, inputs, outputs):
    graph = helper.make_graph(nodes, os.path.basename(rel), inputs, outputs)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="underloc-tests")
    model.ir_version = 8
    onnx.checker.check_model(model)
    path = os.path.join(OUT, rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".tmp"
    onnx.save(model, tmp)
    os.replace(tmp, path)
