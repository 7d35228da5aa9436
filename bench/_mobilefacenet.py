"""An ONNX network with MobileFaceNet's layer plan and random weights (for timing only).

Layer plan (Chen et al., "MobileFaceNets", 2018, Table 1), input 112x112x3, BN folded
into the convolutions (as in an exported inference model), PReLU activations:

    conv3x3 s2 64 -> dw3x3 64 -> bottleneck t=2 c=64 n=5 s=2 -> t=4 c=128 n=1 s=2
    -> t=2 c=128 n=6 s=1 -> t=4 c=128 n=1 s=2 -> t=2 c=128 n=2 s=1 -> conv1x1 512
    -> linear GDConv7x7 (depthwise) 512 -> linear conv1x1 512 -> flatten: (N, 512)

(the paper's last layer is 128-D; insightface's ArcFace MobileFaceNet ``w600k_mbf``
emits 512, which is what the ONNX backend expects from a user model).  A bottleneck
is 1x1 expand + PReLU, 3x3 depthwise (stride s) + PReLU, 1x1 linear projection, with a
residual when s = 1 and the channels match.  He-scaled random weights keep the
activations finite; the output is a meaningless but well-formed embedding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

PLAN = ((2, 64, 5, 2), (4, 128, 1, 2), (2, 128, 6, 1), (4, 128, 1, 2), (2, 128, 2, 1))


def build_mobilefacenet(path: str | Path, *, seed: int = 0, embedding_dim: int = 512) -> Path:
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(seed)
    nodes: list = []
    inits: list = []
    counter = [0]

    def name(prefix: str) -> str:
        counter[0] += 1
        return f"{prefix}{counter[0]}"

    def conv(x: str, c_in: int, c_out: int, k: int, stride: int, *, group: int = 1, act: bool = True) -> str:
        w = name("w")
        b = name("b")
        fan_in = (c_in // group) * k * k
        inits.append(numpy_helper.from_array(
            (rng.standard_normal((c_out, c_in // group, k, k)) * np.sqrt(2.0 / fan_in)).astype(np.float32), w))
        inits.append(numpy_helper.from_array(np.zeros(c_out, np.float32), b))
        y = name("conv")
        pad = k // 2 if k > 1 and k != 7 else 0
        nodes.append(helper.make_node("Conv", [x, w, b], [y], kernel_shape=[k, k], strides=[stride, stride],
                                      pads=[pad] * 4, group=group))
        if not act:
            return y
        s = name("slope")
        inits.append(numpy_helper.from_array(np.full((c_out, 1, 1), 0.25, np.float32), s))
        z = name("prelu")
        nodes.append(helper.make_node("PRelu", [y, s], [z]))
        return z

    x = conv("input", 3, 64, 3, 2)
    x = conv(x, 64, 64, 3, 1, group=64)
    c = 64
    for t, c_out, n, s in PLAN:
        for i in range(n):
            stride = s if i == 0 else 1
            e = conv(x, c, c * t, 1, 1)
            d = conv(e, c * t, c * t, 3, stride, group=c * t)
            p = conv(d, c * t, c_out, 1, 1, act=False)
            if stride == 1 and c == c_out:
                r = name("add")
                nodes.append(helper.make_node("Add", [x, p], [r]))
                p = r
            x, c = p, c_out
    x = conv(x, c, 512, 1, 1)
    x = conv(x, 512, 512, 7, 1, group=512, act=False)  # linear GDConv: 7x7 -> 1x1
    x = conv(x, 512, embedding_dim, 1, 1, act=False)
    nodes.append(helper.make_node("Flatten", [x], ["embedding"], axis=1))
    graph = helper.make_graph(
        nodes, "mobilefacenet_random",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["N", 3, 112, 112])],
        [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", embedding_dim])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="igate-bench")
    model.ir_version = 8
    onnx.checker.check_model(model)
    p = Path(path)
    onnx.save(model, str(p))
    return p


def count_params(path: str | Path) -> int:
    import onnx
    from onnx import numpy_helper

    m = onnx.load(str(path))
    return int(sum(numpy_helper.to_array(t).size for t in m.graph.initializer))
