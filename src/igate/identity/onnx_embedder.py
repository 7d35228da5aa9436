"""ArcFace-class ONNX embedder for a user-supplied model (e.g. insightface ``w600k_mbf.onnx``).

No registry package ships ArcFace weights (they all download at run time), so the
file is the user's.  Contract of the model: one float32 input of shape (N, 3, 112, 112)
(batch may be dynamic), RGB, normalised (x - 127.5) / 127.5; one output (N, D).  The
embedding is L2-normalised here.  Aligned crops use the similarity transform of
:func:`igate.identity.align.arcface_aligned_chip`.

Every way the file can be wrong raises :class:`EmbedderModelError` naming the path:
missing, unreadable, SHA-256 mismatch against the pin, not an ONNX model, or an input
that is not (N, 3, 112, 112).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from igate.identity import align
from igate.identity.embedder import CROP_MODES, Embedder, EmbedderModelError, l2_normalise
from igate.perception.types import FaceDetection

ARCFACE_INPUT_PX = 112


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def arcface_preprocess(chips: np.ndarray) -> np.ndarray:
    """(n, 112, 112, 3) uint8 RGB -> (n, 3, 112, 112) float32 in [-1, 1]: (x - 127.5) / 127.5."""
    x = np.asarray(chips, dtype=np.float32)
    x = (x - 127.5) / 127.5
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


class ArcFaceCropper:
    """The cheap half of the ArcFace embedder (no model needed): aligned or padded 112 px chip."""

    chip_size_px = ARCFACE_INPUT_PX

    def __init__(self, *, crop: str = "aligned", padded_margin: float = 0.2) -> None:
        if crop not in CROP_MODES:
            raise ValueError(f"ArcFace crop: expected one of {CROP_MODES}, got {crop!r}")
        self.crop = crop
        self.padded_margin = float(padded_margin)

    def prepare(self, image_rgb: np.ndarray, detection: FaceDetection) -> np.ndarray:
        if self.crop == "aligned":
            return align.arcface_aligned_chip(image_rgb, detection.keypoints_px, size_px=self.chip_size_px)
        return align.padded_crop(image_rgb, detection.box_px, margin=self.padded_margin, size_px=self.chip_size_px)


class ArcFaceOnnxEmbedder(Embedder):
    chip_size_px = ARCFACE_INPUT_PX

    def __init__(
        self,
        model_path: str | Path,
        *,
        crop: str = "aligned",
        padded_margin: float = 0.2,
        model_sha256: str | None = None,
        intra_op_threads: int = 1,
    ) -> None:
        if crop not in CROP_MODES:
            raise ValueError(f"ArcFaceOnnxEmbedder crop: expected one of {CROP_MODES}, got {crop!r}")
        self.crop = crop
        self.padded_margin = float(padded_margin)
        self._cropper = ArcFaceCropper(crop=crop, padded_margin=padded_margin)
        path = Path(model_path).expanduser()
        if not str(model_path):
            raise EmbedderModelError("arcface_onnx embedder: no model file given (identity.arcface_onnx.model_path)")
        if not path.is_file():
            raise EmbedderModelError(f"arcface_onnx embedder: model file {path} does not exist or is not a file")
        try:
            digest = sha256_file(path)
        except OSError as exc:
            raise EmbedderModelError(f"arcface_onnx embedder: cannot read model file {path}: {exc}") from exc
        if model_sha256 and digest.lower() != model_sha256.strip().lower():
            raise EmbedderModelError(
                f"arcface_onnx embedder: model file {path} has SHA-256 {digest}, expected the pinned {model_sha256}"
            )
        import onnxruntime as ort

        opts = ort.SessionOptions()
        # One thread: the worker process owns one core; the control loop needs the other.
        opts.intra_op_num_threads = int(intra_op_threads)
        opts.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own untyped errors for corrupt files
            raise EmbedderModelError(f"arcface_onnx embedder: {path} is not a loadable ONNX model ({exc})") from exc
        inputs = self._session.get_inputs()
        outputs = self._session.get_outputs()
        if len(inputs) != 1 or len(outputs) < 1:
            raise EmbedderModelError(
                f"arcface_onnx embedder: {path} must have exactly one input and an output, "
                f"has {len(inputs)} inputs and {len(outputs)} outputs"
            )
        shape = list(inputs[0].shape)
        fixed = shape[1:] if len(shape) == 4 else None
        if fixed is None or any(isinstance(d, int) and d != e for d, e in zip(fixed, (3, 112, 112))):
            raise EmbedderModelError(
                f"arcface_onnx embedder: {path} input {inputs[0].name!r} has shape {shape}, expected (N, 3, 112, 112)"
            )
        if "float" not in str(inputs[0].type) or "16" in str(inputs[0].type):
            raise EmbedderModelError(f"arcface_onnx embedder: {path} input type {inputs[0].type}, expected float32")
        self._input_name = inputs[0].name
        self._output_name = outputs[0].name
        self._batch_fixed = shape[0] if isinstance(shape[0], int) else None
        out_shape = list(outputs[0].shape)
        dim = out_shape[-1] if out_shape and isinstance(out_shape[-1], int) else None
        if dim is None:  # dynamic output: learn it from one run on a blank chip
            dim = int(self._run(np.zeros((1, 112, 112, 3), dtype=np.uint8)).shape[-1])
        self.dim = int(dim)
        self.model_sha256 = digest
        suffix = "aligned" if crop == "aligned" else f"padded{self.padded_margin:g}"
        self.embedder_id = f"arcface_onnx:{digest[:16]}/{suffix}"

    def _run(self, chips: np.ndarray) -> np.ndarray:
        x = arcface_preprocess(chips)
        if self._batch_fixed is not None and self._batch_fixed != len(x):
            outs = [self._session.run([self._output_name], {self._input_name: x[i : i + 1]})[0] for i in range(len(x))]
            out = np.concatenate(outs, axis=0)
        else:
            out = self._session.run([self._output_name], {self._input_name: x})[0]
        out = np.asarray(out)
        if out.ndim != 2 or out.shape[0] != len(x):
            raise EmbedderModelError(f"arcface_onnx embedder: model output has shape {out.shape}, expected ({len(x)}, D)")
        return out

    def prepare(self, image_rgb: np.ndarray, detection: FaceDetection) -> np.ndarray:
        return self._cropper.prepare(image_rgb, detection)

    def embed_chips(self, chips: np.ndarray) -> np.ndarray:
        chips = self.check_chips(chips)
        if len(chips) == 0:
            return np.zeros((0, self.dim), dtype=np.float32)
        return l2_normalise(self._run(chips))

    def __repr__(self) -> str:
        return f"ArcFaceOnnxEmbedder(id={self.embedder_id!r}, dim={self.dim})"
