#!/usr/bin/env python3
"""Writes small ONNX models with the SAM2 encoder/decoder contract (samexporter split) and known
outputs, for src/underloc/onnx/sam2_test.cc.

Run with Debian's python3 (python3-onnx): /usr/bin/python3 make_sam2_models.py OUT_DIR
No weights, nothing downloaded; opset 17, IR version 8.

Encoder  image [1,3,1024,1024] -> high_res_feats_0 = AveragePool4(image)  [1,3,256,256]
                                  high_res_feats_1 = AveragePool8(image)  [1,3,128,128]
                                  image_embed      = AveragePool16(image) [1,3,64,64]
Decoder  masks [n,3,256,256]: logit(u, v) = label * SLOPE * (R_k - d) - 1000 * has_mask_input,
         d = distance from the low-res pixel centre (4 (u + 0.5), 4 (v + 0.5)) in the 1024 frame
         to the first prompt point; R = (64, 32, -1000) for masks 0, 1, 2 (mask 2 is empty).
         iou_predictions [n,3] = (0.95, 0.9, 0.5) + 0 * mean(image_embed).
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

F = TensorProto.FLOAT
from onnx_gen_common import OUT, const, save  # noqa: E402  (shared helpers)
SLOPE = 4.0
RADII = [64.0, 32.0, -1000.0]
IOUS = [0.95, 0.9, 0.5]
vi = helper.make_tensor_value_info



def encoder(rel, side=1024):
    nodes = [helper.make_node("AveragePool", ["image"], [name], kernel_shape=[k, k], strides=[k, k])
             for name, k in (("high_res_feats_0", 4), ("high_res_feats_1", 8), ("image_embed", 16))]
    save(rel, nodes, [vi("image", F, [1, 3, side, side])],
         [vi("high_res_feats_0", F, [1, 3, side // 4, side // 4]),
          vi("high_res_feats_1", F, [1, 3, side // 8, side // 8]),
          vi("image_embed", F, [1, 3, side // 16, side // 16])])


def decoder(rel, coords_name="point_coords"):
    g = (np.arange(256, dtype=np.float32) + 0.5) * 4.0
    nodes = [
        const("gx", g.reshape(1, 1, 1, 256)), const("gy", g.reshape(1, 1, 256, 1)),
        const("radii", np.array(RADII, np.float32).reshape(1, 3, 1, 1)),
        const("slope", np.array(SLOPE, np.float32)), const("big", np.array(1000.0, np.float32)),
        const("zero", np.array(0.0, np.float32)),
        const("ious", np.array(IOUS, np.float32).reshape(1, 3)),
        const("i0", np.array([0], np.int64)), const("i1", np.array([1], np.int64)),
        const("i2", np.array([2], np.int64)), const("ax1", np.array([1], np.int64)),
        const("ax2", np.array([2], np.int64)), const("three", np.array([3], np.int64)),
        const("shape4", np.array([-1, 1, 1, 1], np.int64)),
        # first point of each prompt: x, y -> [n,1,1,1]
        helper.make_node("Slice", [coords_name, "i0", "i1", "ax1"], ["p0"]),  # [n,1,2]
        helper.make_node("Slice", ["p0", "i0", "i1", "ax2"], ["px3"]),
        helper.make_node("Slice", ["p0", "i1", "i2", "ax2"], ["py3"]),
        helper.make_node("Reshape", ["px3", "shape4"], ["px"]),
        helper.make_node("Reshape", ["py3", "shape4"], ["py"]),
        helper.make_node("Sub", ["gx", "px"], ["dx"]),  # [n,1,1,256]
        helper.make_node("Sub", ["gy", "py"], ["dy"]),  # [n,1,256,1]
        helper.make_node("Mul", ["dx", "dx"], ["dx2"]),
        helper.make_node("Mul", ["dy", "dy"], ["dy2"]),
        helper.make_node("Add", ["dx2", "dy2"], ["d2"]),  # [n,1,256,256]
        helper.make_node("Sqrt", ["d2"], ["d"]),
        helper.make_node("Sub", ["radii", "d"], ["rd"]),  # [n,3,256,256]
        helper.make_node("Mul", ["rd", "slope"], ["cone"]),
        # label of the first point, has_mask_input: [n,1,1,1]
        helper.make_node("Slice", ["point_labels", "i0", "i1", "ax1"], ["lab2"]),
        helper.make_node("Reshape", ["lab2", "shape4"], ["lab"]),
        helper.make_node("Reshape", ["has_mask_input", "shape4"], ["hm"]),
        helper.make_node("Mul", ["hm", "big"], ["hmb"]),
        helper.make_node("Mul", ["cone", "lab"], ["labelled"]),
        helper.make_node("Sub", ["labelled", "hmb"], ["masks"]),
        # iou_predictions [n,3]; touches the embeddings and mask_input so they must be fed
        helper.make_node("Shape", [coords_name], ["cshape"]),
        helper.make_node("Slice", ["cshape", "i0", "i1", "i0"], ["n"]),
        helper.make_node("Concat", ["n", "three"], ["ishape"], axis=0),
        helper.make_node("Expand", ["ious", "ishape"], ["ious_n"]),
        helper.make_node("ReduceMean", ["image_embed"], ["m0"], keepdims=0),
        helper.make_node("ReduceMean", ["high_res_feats_0"], ["m1"], keepdims=0),
        helper.make_node("ReduceMean", ["high_res_feats_1"], ["m2"], keepdims=0),
        helper.make_node("ReduceMean", ["mask_input"], ["m3"], keepdims=0),
        helper.make_node("Sum", ["m0", "m1", "m2", "m3"], ["msum"]),
        helper.make_node("Mul", ["msum", "zero"], ["mz"]),
        helper.make_node("Add", ["ious_n", "mz"], ["iou_predictions"]),
    ]
    save(rel, nodes,
         [vi("image_embed", F, [1, 3, 64, 64]), vi("high_res_feats_0", F, [1, 3, 256, 256]),
          vi("high_res_feats_1", F, [1, 3, 128, 128]), vi(coords_name, F, ["n", "p", 2]),
          vi("point_labels", F, ["n", "p"]), vi("mask_input", F, ["n", 1, 256, 256]),
          vi("has_mask_input", F, ["n"])],
         [vi("masks", F, ["n", 3, 256, 256]), vi("iou_predictions", F, ["n", 3])])


encoder("sam2/sam2_fake_encoder.onnx")
decoder("sam2/sam2_fake_decoder.onnx")
encoder("sam2_bad/encoder_512.onnx", side=512)
decoder("sam2_bad/decoder_wrong_name.onnx", coords_name="point_coord")
