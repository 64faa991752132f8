#!/usr/bin/env python3
"""Writes small ONNX models with UnderLoc's model contracts and known outputs, for the onnx tests.

Run with Debian's python3 (python3-onnx): /usr/bin/python3 make_test_models.py OUT_DIR
Every graph is built from constants and simple ops (no weights, nothing downloaded), so a test
knows exactly what each output must be. Opset 17, IR version 8 (ONNX Runtime >= 1.14 runs them).
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

F, I64 = TensorProto.FLOAT, TensorProto.INT64
from onnx_gen_common import OUT, const, save  # noqa: E402  (shared helpers)



vi = helper.make_tensor_value_info

# --- generic wrapper tests: y = x + 1, z = 2 x ------------------------------------------------
save("add_one.onnx",
     [const("one", np.array(1, np.float32)), const("two", np.array(2, np.float32)),
      helper.make_node("Add", ["x", "one"], ["y"]), helper.make_node("Mul", ["x", "two"], ["z"])],
     [vi("x", F, [2, "n"])], [vi("y", F, [2, "n"]), vi("z", F, [2, "n"])])

# --- XFeat contract: images [1,3,64,40] (64 rows, 40 columns) -> constant keypoints ------------
XF_KPTS = np.array([[0, 0], [39, 63], [10, 20], [5.5, 7.25]], np.float32)
XF_SCORES = np.array([0.2, 0.9, 0.5, 0.9], np.float32)
XF_DESC = np.arange(16, dtype=np.float32).reshape(4, 4) / 10.0


def xfeat(rel, kpts, scores, desc, channels=3):
    save(rel,
         [const("keypoints", kpts), const("scores", scores), const("descriptors", desc)],
         [vi("images", F, [1, channels, 64, 40])],
         [vi("keypoints", F, ["n", 2]), vi("descriptors", F, ["n", desc.shape[1]]), vi("scores", F, ["n"])])


xfeat("xfeat/xfeat_4_40x64.onnx", XF_KPTS, XF_SCORES, XF_DESC)
xfeat("xfeat/xfeat_2_40x64.onnx", XF_KPTS[:2], XF_SCORES[:2], XF_DESC[:2])
xfeat("bad/xfeat_wrong_channels.onnx", XF_KPTS, XF_SCORES, XF_DESC, channels=1)

# --- LighterGlue contract: matches constant, scores = sum(kpts0 normalised) + 10 --------------
def glue(rel, names, matches, kdims=3, out_names=("matches", "scores"), kpts_type=F):
    k0, k1, d0, d1 = names
    nodes = [const("ten", np.array(10, np.float32)), const("axes", np.array([2], np.int64)),
             const(out_names[0], matches)]
    src = k0
    if kpts_type != F:
        nodes.append(helper.make_node("Cast", [k0], ["k0f"], to=F))
        src = "k0f"
    if kdims == 3:
        nodes += [helper.make_node("ReduceSum", [src, "axes"], ["s3"], keepdims=0),  # [1, N0]
                  const("flat", np.array([-1], np.int64)),
                  helper.make_node("Reshape", ["s3", "flat"], ["s1"]),
                  helper.make_node("Add", ["s1", "ten"], [out_names[1]])]
    else:
        nodes += [const("axes1", np.array([1], np.int64)),
                  helper.make_node("ReduceSum", [src, "axes1"], ["s1"], keepdims=0),
                  helper.make_node("Add", ["s1", "ten"], [out_names[1]])]
    kshape = [1, "n0", 2] if kdims == 3 else ["n0", 2]
    save(rel, nodes,
         [vi(k0, kpts_type, kshape), vi(k1, F, [1, "n1", 2]), vi(d0, F, [1, "n0", 4]), vi(d1, F, [1, "n1", 4])],
         [vi(out_names[0], I64, ["m", 2]), vi(out_names[1], F, ["m"])])


GLUE_NAMES = ("kpts0", "kpts1", "desc0", "desc1")
glue("glue/lighterglue_fake.onnx", GLUE_NAMES, np.array([[0, 1], [1, 0]], np.int64))
glue("bad/lighterglue_wrong_name.onnx", ("keypoints0", "kpts1", "desc0", "desc1"), np.array([[0, 1], [1, 0]], np.int64))
glue("bad/lighterglue_wrong_rank.onnx", GLUE_NAMES, np.array([[0, 1], [1, 0]], np.int64), kdims=2)
glue("bad/lighterglue_wrong_dtype.onnx", GLUE_NAMES, np.array([[0, 1], [1, 0]], np.int64), kpts_type=I64)
glue("bad/lighterglue_out_of_range.onnx", GLUE_NAMES, np.array([[0, 5], [1, 0]], np.int64))
# LightGlue-ONNX legacy matcher: same graph, names matches0 / mscores0.
glue("glue/lightglue_legacy.onnx", GLUE_NAMES, np.array([[1, 0], [0, 1]], np.int64),
     out_names=("matches0", "mscores0"))

# --- COLMAP LightGlue: + image_size0/1 int64 [1,2]; matches0 [1,N0] = floor(kpts0.x),
#     mscores0 [1,N0] = image_size0.w / 1000 + 0 * kpts0.y ---------------------------------------
save("glue/lightglue_colmap.onnx",
     [const("i0", np.array([0], np.int64)), const("i1", np.array([1], np.int64)), const("i2", np.array([2], np.int64)),
      const("ax2", np.array([2], np.int64)), const("ax1", np.array([1], np.int64)),
      const("zero", np.array(0, np.float32)), const("k", np.array(1000, np.float32)),
      helper.make_node("Slice", ["kpts0", "i0", "i1", "ax2"], ["kx"]),  # [1,N0,1]
      helper.make_node("Squeeze", ["kx", "ax2"], ["kx2"]),  # [1,N0]
      helper.make_node("Floor", ["kx2"], ["kxf"]),
      helper.make_node("Cast", ["kxf"], ["matches0"], to=I64),
      helper.make_node("Slice", ["image_size0", "i0", "i1", "ax1"], ["w"]),  # [1,1]
      helper.make_node("Cast", ["w"], ["wf"], to=F),
      helper.make_node("Div", ["wf", "k"], ["wk"]),
      helper.make_node("Mul", ["kx2", "zero"], ["z"]),
      helper.make_node("Add", ["z", "wk"], ["mscores0"])],
     [vi("kpts0", F, [1, "n0", 2]), vi("kpts1", F, [1, "n1", 2]), vi("desc0", F, [1, "n0", 4]),
      vi("desc1", F, [1, "n1", 4]), vi("image_size0", I64, [1, 2]), vi("image_size1", I64, [1, 2])],
     [vi("matches0", I64, [1, "n0"]), vi("mscores0", F, [1, "n0"])])

# --- SuperPoint dense heatmap: scores = image (squeezed), descriptors = [avgpool8, 1 - avgpool8] -
save("superpoint/superpoint_dense.onnx",
     [const("ax1", np.array([1], np.int64)), const("one", np.array(1, np.float32)),
      helper.make_node("Squeeze", ["image", "ax1"], ["scores"]),
      helper.make_node("AveragePool", ["image"], ["avg"], kernel_shape=[8, 8], strides=[8, 8]),
      helper.make_node("Sub", ["one", "avg"], ["inv"]),
      helper.make_node("Concat", ["avg", "inv"], ["descriptors"], axis=1)],
     [vi("image", F, [1, 1, "h", "w"])],
     [vi("scores", F, [1, "h", "w"]), vi("descriptors", F, [1, 2, "hc", "wc"])])

# --- SuperPoint dense logits: scores = [SpaceToDepth8(image); 0] (65 channels), descriptors as above
save("superpoint/superpoint_logits.onnx",
     [const("one", np.array(1, np.float32)), const("zero", np.array(0, np.float32)),
      helper.make_node("SpaceToDepth", ["image"], ["s2d"], blocksize=8),
      helper.make_node("AveragePool", ["image"], ["avg"], kernel_shape=[8, 8], strides=[8, 8]),
      helper.make_node("Mul", ["avg", "zero"], ["dust"]),
      helper.make_node("Concat", ["s2d", "dust"], ["scores"], axis=1),
      helper.make_node("Sub", ["one", "avg"], ["inv"]),
      helper.make_node("Concat", ["avg", "inv"], ["descriptors"], axis=1)],
     [vi("image", F, [1, 1, "h", "w"])],
     [vi("scores", F, [1, 65, "hc", "wc"]), vi("descriptors", F, [1, 2, "hc", "wc"])])

# --- SuperPoint sparse (LightGlue-ONNX legacy): constant int64 keypoints ----------------------
save("superpoint/superpoint_sparse.onnx",
     [const("keypoints", np.array([[[4, 4], [15, 7], [8, 0]]], np.int64)),
      const("scores", np.array([[0.1, 0.7, 0.4]], np.float32)),
      const("descriptors", np.eye(3, 4, dtype=np.float32)[None])],
     [vi("image", F, [1, 1, "h", "w"])],
     [vi("keypoints", I64, [1, "n", 2]), vi("scores", F, [1, "n"]), vi("descriptors", F, [1, "n", 4])])

# --- LightGlue-ONNX end-to-end: images [B,1,16,24]; keypoints [B,2,2] = const + 0 * mean(image) --
save("glue/superpoint_lightglue_e2e.onnx",
     [const("kc", np.array([[[0, 0], [23, 15]]], np.float32)), const("zero", np.array(0, np.float32)),
      const("axes", np.array([1, 2, 3], np.int64)), const("unsq", np.array([2], np.int64)),
      helper.make_node("ReduceMean", ["images"], ["m"], axes=[1, 2, 3], keepdims=0),  # [B]
      helper.make_node("Mul", ["m", "zero"], ["m0"]),
      const("shape", np.array([-1, 1, 1], np.int64)),
      helper.make_node("Reshape", ["m0", "shape"], ["m3"]),
      helper.make_node("Add", ["m3", "kc"], ["kf"]),
      helper.make_node("Cast", ["kf"], ["keypoints"], to=I64),
      const("matches", np.array([[0, 0, 1], [1, 1, 0]], np.int64)),
      const("mscores", np.array([0.5, 0.7], np.float32))],
     [vi("images", F, ["b", 1, 16, 24])],
     [vi("keypoints", I64, ["b", 2, 2]), vi("matches", I64, ["m", 3]), vi("mscores", F, ["m"])])

# --- global descriptors: mean per channel; identity (flatten) at 8 x 6 -------------------------
save("global/global_mean.onnx",
     [helper.make_node("ReduceMean", ["input"], ["descriptor"], axes=[2, 3], keepdims=0)],
     [vi("input", F, [1, 3, "h", "w"])], [vi("descriptor", F, [1, 3])])
save("global/global_flatten.onnx",
     [helper.make_node("Flatten", ["input"], ["features"], axis=1),
      helper.make_node("ReduceMean", ["input"], ["descriptor"], axes=[2, 3], keepdims=0)],
     [vi("input", F, [1, 3, 6, 8])], [vi("descriptor", F, [1, 3]), vi("features", F, [1, 144])])

# --- global descriptors for the global-descriptor stage's end-to-end tests ----------------------
# "Tiny image": [1,3,64,64] averaged over 8 x 8 blocks -> [1,192] (custom preset, given a size).
save("global/tiny_image.onnx",
     [helper.make_node("AveragePool", ["image"], ["pooled"], kernel_shape=[8, 8], strides=[8, 8]),
      helper.make_node("Flatten", ["pooled"], ["descriptor"], axis=1)],
     [vi("image", F, [1, 3, 64, 64])], [vi("descriptor", F, [1, 192])])
# The mixvpr preset's contract, [1,3,320,320] -> [1,4096]: grey, 5 x 5 block means, flattened.
save("global_models/mixvpr_tiny.onnx",
     [helper.make_node("ReduceMean", ["image"], ["grey"], axes=[1], keepdims=1),
      helper.make_node("AveragePool", ["grey"], ["pooled"], kernel_shape=[5, 5], strides=[5, 5]),
      helper.make_node("Flatten", ["pooled"], ["descriptor"], axis=1)],
     [vi("image", F, [1, 3, 320, 320])], [vi("descriptor", F, [1, 4096])])
# The same contract as tiny_image.onnx with other weights (x 2): another file under the same name
# must be refused by an index built with the first.
save("global/tiny_image_x2.onnx",
     [const("two", np.array(2, np.float32)),
      helper.make_node("AveragePool", ["image"], ["pooled"], kernel_shape=[8, 8], strides=[8, 8]),
      helper.make_node("Mul", ["pooled", "two"], ["scaled"]),
      helper.make_node("Flatten", ["scaled"], ["descriptor"], axis=1)],
     [vi("image", F, [1, 3, 64, 64])], [vi("descriptor", F, [1, 192])])
