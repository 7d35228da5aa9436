"""IGate's hand-tracking graph: MediaPipe 0.10.14's with gated palm detection and parallel hands.

Derived from google/mediapipe v0.10.14
``mediapipe/modules/hand_landmark/hand_landmark_tracking_cpu.pbtxt``
(Copyright The MediaPipe Authors, Apache License 2.0,
https://www.apache.org/licenses/LICENSE-2.0).  Changes, both measured in
``python -m bench.binding`` (bench/results/issue16-hands-*.md):

1. **Palm detection is gated from Python.**  The stock graph re-runs palm detection on every
   call while it tracks fewer hands than ``num_hands`` (a ``GateCalculator`` with
   ``DISALLOW:prev_has_enough_hands``), so with the operator alone and ``max_num_hands = 2``
   every call pays palm detection + landmarks (~2.3x one hand).  Here that gate reads an input
   stream ``palm_allow`` (bool) instead; :class:`HandTrackingGraph` callers decide.  Fed
   ``n_tracked_previous < max_num_hands`` it is the stock rule exactly (the previous call's
   rects from landmarks are one per output hand, and a reset clears both).
2. **One landmark branch per hand, concurrently.**  The stock graph loops over the hand
   rects (``BeginLoop``/``EndLoop``), so the landmark model runs once per hand, sequentially.
   Here rect *i* goes to its own ``HandLandmarkCpu`` node (``GetNormalizedRectVectorItem``,
   empty when there are fewer rects), and the per-hand outputs are concatenated in index
   order, so order and content equal the loop's.  The graph's default executor has
   ``min(cores, nodes)`` threads (2 here), so two hands' models can run on two cores.  Each
   branch loads its own interpreter (XNNPACK, 1 thread on Linux as stock).  ROIs for the next
   call are computed from the concatenated landmarks as in the stock graph.  Selectable
   (``perception.hand_landmark_parallel``): with ``parallel = False`` the stock loop is kept.

Everything else (palm detection, association of palm rects with the previous rects,
``HandLandmarkCpu`` itself, thresholds) is the stock subgraphs registered in the wheel's
binary; nothing is downloaded.  With ``palm_allow = n_prev < max_num_hands`` the outputs are
identical to ``mp.solutions.hands.Hands`` (``tests/perception/test_hand_graph.py``).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

__all__ = ["HandTrackingGraph", "graph_text"]

_HEAD = """
input_stream: "image"
input_stream: "palm_allow"
input_side_packet: "num_hands"
input_side_packet: "model_complexity"
input_side_packet: "use_prev_landmarks"
output_stream: "multi_hand_landmarks"
output_stream: "multi_hand_world_landmarks"
output_stream: "multi_handedness"

# Stock: previous rects from landmarks, unless use_prev_landmarks is false (static images).
node {
  calculator: "GateCalculator"
  input_side_packet: "ALLOW:use_prev_landmarks"
  input_stream: "prev_hand_rects_from_landmarks"
  output_stream: "gated_prev_hand_rects_from_landmarks"
  options: { [mediapipe.GateCalculatorOptions.ext] { allow: true } }
}
# Changed: palm detection runs when the caller allows it (stock: while fewer hands than
# num_hands were tracked on the previous image).
node {
  calculator: "GateCalculator"
  input_stream: "image"
  input_stream: "ALLOW:palm_allow"
  output_stream: "palm_detection_image"
}
node {
  calculator: "PalmDetectionCpu"
  input_side_packet: "MODEL_COMPLEXITY:model_complexity"
  input_stream: "IMAGE:palm_detection_image"
  output_stream: "DETECTIONS:all_palm_detections"
}
node {
  calculator: "ClipDetectionVectorSizeCalculator"
  input_stream: "all_palm_detections"
  output_stream: "palm_detections"
  input_side_packet: "num_hands"
}
node {
  calculator: "ImagePropertiesCalculator"
  input_stream: "IMAGE:palm_detection_image"
  output_stream: "SIZE:palm_detection_image_size"
}
node {
  calculator: "BeginLoopDetectionCalculator"
  input_stream: "ITERABLE:palm_detections"
  input_stream: "CLONE:palm_detection_image_size"
  output_stream: "ITEM:palm_detection"
  output_stream: "CLONE:image_size_for_palms"
  output_stream: "BATCH_END:palm_detections_timestamp"
}
node {
  calculator: "PalmDetectionDetectionToRoi"
  input_stream: "DETECTION:palm_detection"
  input_stream: "IMAGE_SIZE:image_size_for_palms"
  output_stream: "ROI:hand_rect_from_palm_detection"
}
node {
  calculator: "EndLoopNormalizedRectCalculator"
  input_stream: "ITEM:hand_rect_from_palm_detection"
  input_stream: "BATCH_END:palm_detections_timestamp"
  output_stream: "ITERABLE:hand_rects_from_palm_detections"
}
# Stock: previous rects win over overlapping palm rects.
node {
  calculator: "AssociationNormRectCalculator"
  input_stream: "hand_rects_from_palm_detections"
  input_stream: "gated_prev_hand_rects_from_landmarks"
  output_stream: "hand_rects"
  options: { [mediapipe.AssociationCalculatorOptions.ext] { min_similarity_threshold: 0.5 } }
}
node {
  calculator: "ImagePropertiesCalculator"
  input_stream: "IMAGE_CPU:image"
  output_stream: "SIZE:image_size"
}
"""

_BRANCH = """
# Changed: hand {i} on its own HandLandmarkCpu node (stock: a sequential loop over hand_rects).
node {{
  calculator: "GetNormalizedRectVectorItemCalculator"
  input_stream: "VECTOR:hand_rects"
  output_stream: "ITEM:hand_rect_{i}"
  options: {{ [mediapipe.GetVectorItemCalculatorOptions.ext] {{ item_index: {i} output_empty_on_oob: true }} }}
}}
node {{
  calculator: "HandLandmarkCpu"
  input_side_packet: "MODEL_COMPLEXITY:model_complexity"
  input_stream: "IMAGE:image"
  input_stream: "ROI:hand_rect_{i}"
  output_stream: "LANDMARKS:hand_landmarks_{i}"
  output_stream: "WORLD_LANDMARKS:hand_world_landmarks_{i}"
  output_stream: "HANDEDNESS:handedness_{i}"
}}
"""

def _rects_fed_back(batch_end: str) -> str:
    """The stock ending of both loops: the per-hand ROIs gathered and fed back to the next image."""
    return f"""node {{
  calculator: "EndLoopNormalizedRectCalculator"
  input_stream: "ITEM:single_hand_rect_from_landmarks"
  input_stream: "BATCH_END:{batch_end}"
  output_stream: "ITERABLE:hand_rects_from_landmarks"
}}
node {{
  calculator: "PreviousLoopbackCalculator"
  input_stream: "MAIN:image"
  input_stream: "LOOP:hand_rects_from_landmarks"
  input_stream_info: {{ tag_index: "LOOP" back_edge: true }}
  output_stream: "PREV_LOOP:prev_hand_rects_from_landmarks"
}}
"""


_LOOP = """
# Stock (parallel = False): one HandLandmarkCpu node looping over hand_rects, sequentially.
node {
  calculator: "BeginLoopNormalizedRectCalculator"
  input_stream: "ITERABLE:hand_rects"
  input_stream: "CLONE:0:image"
  input_stream: "CLONE:1:image_size"
  output_stream: "ITEM:single_hand_rect"
  output_stream: "CLONE:0:image_for_landmarks"
  output_stream: "CLONE:1:image_size_for_landmarks"
  output_stream: "BATCH_END:hand_rects_timestamp"
}
node {
  calculator: "HandLandmarkCpu"
  input_side_packet: "MODEL_COMPLEXITY:model_complexity"
  input_stream: "IMAGE:image_for_landmarks"
  input_stream: "ROI:single_hand_rect"
  output_stream: "LANDMARKS:single_hand_landmarks"
  output_stream: "WORLD_LANDMARKS:single_hand_world_landmarks"
  output_stream: "HANDEDNESS:single_handedness"
}
node {
  calculator: "EndLoopClassificationListCalculator"
  input_stream: "ITEM:single_handedness"
  input_stream: "BATCH_END:hand_rects_timestamp"
  output_stream: "ITERABLE:multi_handedness"
}
node {
  calculator: "HandLandmarkLandmarksToRoi"
  input_stream: "IMAGE_SIZE:image_size_for_landmarks"
  input_stream: "LANDMARKS:single_hand_landmarks"
  output_stream: "ROI:single_hand_rect_from_landmarks"
}
node {
  calculator: "EndLoopNormalizedLandmarkListVectorCalculator"
  input_stream: "ITEM:single_hand_landmarks"
  input_stream: "BATCH_END:hand_rects_timestamp"
  output_stream: "ITERABLE:multi_hand_landmarks"
}
node {
  calculator: "EndLoopLandmarkListVectorCalculator"
  input_stream: "ITEM:single_hand_world_landmarks"
  input_stream: "BATCH_END:hand_rects_timestamp"
  output_stream: "ITERABLE:multi_hand_world_landmarks"
}
""" + _rects_fed_back("hand_rects_timestamp")

_TAIL = """
# Stock: rects from landmarks for the next image, fed back.
node {
  calculator: "BeginLoopNormalizedLandmarkListVectorCalculator"
  input_stream: "ITERABLE:multi_hand_landmarks"
  input_stream: "CLONE:image_size"
  output_stream: "ITEM:single_hand_landmarks"
  output_stream: "CLONE:image_size_for_landmarks"
  output_stream: "BATCH_END:hand_landmarks_timestamp"
}
node {
  calculator: "HandLandmarkLandmarksToRoi"
  input_stream: "IMAGE_SIZE:image_size_for_landmarks"
  input_stream: "LANDMARKS:single_hand_landmarks"
  output_stream: "ROI:single_hand_rect_from_landmarks"
}
""" + _rects_fed_back("hand_landmarks_timestamp")


def _concat(calculator: str, prefix: str, out: str, n: int) -> str:
    ins = "\n".join(f'  input_stream: "{prefix}_{i}"' for i in range(n))
    return f'node {{\n  calculator: "{calculator}"\n{ins}\n  output_stream: "{out}"\n}}\n'


def graph_text(max_num_hands: int, *, parallel: bool = True) -> str:
    """The CalculatorGraphConfig (text format): ``max_num_hands`` landmark branches, or with
    ``parallel = False`` the stock sequential loop (only the palm-detection gate changed)."""
    n = int(max_num_hands)
    if not 1 <= n <= 4:
        raise ValueError(f"max_num_hands: expected 1..4, got {max_num_hands!r}")
    if not parallel:
        return _HEAD + _LOOP
    return "".join([
        _HEAD, *(_BRANCH.format(i=i) for i in range(n)),
        _concat("ConcatenateNormalizedLandmarkListVectorCalculator", "hand_landmarks", "multi_hand_landmarks", n),
        _concat("ConcatenateLandmarkListVectorCalculator", "hand_world_landmarks", "multi_hand_world_landmarks", n),
        _concat("ConcatenateClassificationListVectorCalculator", "handedness", "multi_handedness", n),
        _TAIL,
    ])


@lru_cache(maxsize=8)
def _threshold_node_names(max_num_hands: int, parallel: bool) -> tuple[str, tuple[str, ...]]:
    """(palm score node, landmark presence nodes) as named after subgraph expansion."""
    from mediapipe.framework import calculator_pb2  # noqa: PLC0415
    from mediapipe.python._framework_bindings import validated_graph_config  # noqa: PLC0415

    v = validated_graph_config.ValidatedGraphConfig()
    v.initialize(graph_config=graph_text(max_num_hands, parallel=parallel))
    cfg = calculator_pb2.CalculatorGraphConfig()
    cfg.ParseFromString(v.binary_config)
    names = [n.name for n in cfg.node]
    palm = [s for s in names if s.endswith("palmdetectioncpu__TensorsToDetectionsCalculator")]
    presence = tuple(s for s in names if s.endswith("__ThresholdingCalculator"))
    if len(palm) != 1 or len(presence) != (max_num_hands if parallel else 1):  # pragma: no cover - a wheel other than 0.10.14
        raise RuntimeError(f"unexpected expanded hand graph: palm {palm}, presence {presence}")
    return palm[0], presence


def _solution_base() -> Any:
    from igate.perception._mp import solutions  # noqa: PLC0415

    solutions()  # the warning filter, and the import of MediaPipe
    # The options extension must be known to Python's protobuf: SolutionBase round-trips the
    # config through Python, and an unknown extension would be dropped there (item_index lost).
    from mediapipe.calculators.core import get_vector_item_calculator_pb2  # noqa: F401, PLC0415
    from mediapipe.python.solution_base import SolutionBase  # noqa: PLC0415

    return SolutionBase


class HandTrackingGraph:
    """:func:`graph_text` run through ``mediapipe.python.solution_base.SolutionBase``.

    ``process(rgb, palm_detection=...)`` returns the same NamedTuple fields as
    ``mp.solutions.hands.Hands.process`` (``multi_hand_landmarks``, ``multi_hand_world_landmarks``,
    ``multi_handedness``).
    """

    def __init__(self, *, max_num_hands: int, model_complexity: int, min_detection_confidence: float,
                 min_tracking_confidence: float, static_image_mode: bool, parallel: bool = True) -> None:
        palm, presence = _threshold_node_names(int(max_num_hands), bool(parallel))
        params: dict[str, Any] = {f"{palm}.min_score_thresh": float(min_detection_confidence)}
        params.update({f"{p}.threshold": float(min_tracking_confidence) for p in presence})
        self._sb = _solution_base()(
            graph_config=graph_text(max_num_hands, parallel=parallel),
            side_inputs={"model_complexity": int(model_complexity), "num_hands": int(max_num_hands),
                         "use_prev_landmarks": not static_image_mode},
            calculator_params=params,
            outputs=["multi_hand_landmarks", "multi_hand_world_landmarks", "multi_handedness"],
        )

    def process(self, rgb: np.ndarray, *, palm_detection: bool) -> Any:
        return self._sb.process({"image": rgb, "palm_allow": bool(palm_detection)})

    def reset(self) -> None:
        self._sb.reset()

    def close(self) -> None:
        self._sb.close()
