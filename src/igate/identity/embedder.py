"""The face-embedder interface: a crop stage and an embedding stage.

An embedder is split in two because the two halves have very different costs and
must run in different places:

* :meth:`Embedder.prepare` turns (frame image, one MediaPipe detection) into a small
  fixed-size RGB chip (dlib: 150x150 aligned by the 5-point predictor, ~1 ms;
  ArcFace: 112x112 by a similarity transform, <1 ms).  Cheap: it runs where the frame
  is, i.e. in the caller's process.
* :meth:`Embedder.embed_chips` turns chips into unit-length embeddings.  Expensive
  (dlib ~100 ms per face on the target CPU, holding the GIL), so the live system runs
  it in a separate process (:mod:`igate.identity.worker`), which only ever receives
  chips, never frames.

Every embedding leaving an embedder is **L2-normalised float32** (dlib's raw
descriptor norms are 1.32-1.63), so the cosine is a dot product.

Backends: dlib's ResNet (kind 'dlib', offline from the registry) in two implementations,
:class:`igate.identity.dlib_onnx.DlibOnnxEmbedder` (default: the .dat rebuilt for
onnxruntime) and :class:`igate.identity.dlib_embedder.DlibEmbedder` (dlib-bin itself, the
reference and the fallback), and :class:`igate.identity.onnx_embedder.ArcFaceOnnxEmbedder`
(a user-supplied ArcFace ONNX file).  :class:`EmbedderSpec` is the small picklable
description a worker process rebuilds its embedder from.
"""

from __future__ import annotations

import abc
import dataclasses
import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from igate.config import IdentityConfig

import numpy as np

from igate.errors import UserError
from igate.perception.types import FaceDetection

CROP_MODES = ("aligned", "padded")
EMBEDDER_KINDS = ("dlib", "arcface_onnx")
DLIB_BACKENDS = ("onnx", "dlib")

log = logging.getLogger(__name__)


class IdentityError(UserError):
    """Base of the identity package's typed errors (user-facing: printed, not a traceback)."""


class EmbedderModelError(IdentityError):
    """A model file is missing, unreadable, corrupt, has the wrong hash or the wrong shape."""


class CropError(IdentityError):
    """A detection cannot be turned into a crop (empty box, bad image, bad keypoints)."""


class EmbedderWorkerError(IdentityError):
    """The embedder process failed to start, died, or reported an error."""


@dataclass(frozen=True)
class EmbedderSpec:
    """Picklable recipe for an embedder (what a worker process builds in its own memory).

    kind: 'dlib' | 'arcface_onnx'; crop: 'aligned' | 'padded'; padded_margin: the
    padded crop's margin on each side as a fraction of the box; model_path /
    model_sha256: the ONNX file and its optional SHA-256 pin (arcface_onnx; for dlib's
    onnx backend, set by :meth:`resolved`: the cached build and its hash).
    dlib_backend: 'onnx' | 'dlib' (kind 'dlib' only); onnx_threads / cache_dir: the onnx
    backend's intra-op threads and cache directory ('' = the per-user default).
    """

    kind: str = "dlib"
    crop: str = "aligned"
    padded_margin: float = 0.2
    model_path: str = ""
    model_sha256: str = ""
    dlib_backend: str = "onnx"
    onnx_threads: int = 1
    cache_dir: str = ""

    def __post_init__(self) -> None:
        if self.kind not in EMBEDDER_KINDS:
            raise ValueError(f"EmbedderSpec.kind: expected one of {EMBEDDER_KINDS}, got {self.kind!r}")
        if self.crop not in CROP_MODES:
            raise ValueError(f"EmbedderSpec.crop: expected one of {CROP_MODES}, got {self.crop!r}")
        if not (0.0 <= self.padded_margin <= 2.0):
            raise ValueError(f"EmbedderSpec.padded_margin: expected a fraction in [0, 2], got {self.padded_margin!r}")
        if self.dlib_backend not in DLIB_BACKENDS:
            raise ValueError(f"EmbedderSpec.dlib_backend: expected one of {DLIB_BACKENDS}, got {self.dlib_backend!r}")
        if int(self.onnx_threads) < 1:
            raise ValueError(f"EmbedderSpec.onnx_threads: expected >= 1, got {self.onnx_threads!r}")
        if self.kind == "arcface_onnx" and not self.model_path:
            raise EmbedderModelError(
                "arcface_onnx embedder: no model file given (set identity.arcface_onnx.model_path "
                "to a user-supplied ArcFace ONNX model such as insightface's w600k_mbf.onnx)"
            )

    @classmethod
    def from_config(cls, ident: IdentityConfig) -> "EmbedderSpec":
        return cls(
            kind=ident.embedder,
            crop=ident.crop,
            padded_margin=float(ident.padded_crop_margin),
            model_path=str(ident.arcface_onnx.model_path or "") if ident.embedder == "arcface_onnx" else "",
            model_sha256=str(ident.arcface_onnx.model_sha256 or "") if ident.embedder == "arcface_onnx" else "",
            dlib_backend=str(ident.dlib.backend),
            onnx_threads=int(ident.dlib.onnx_threads),
            cache_dir=str(ident.dlib.cache_dir or ""),
        )

    @property
    def uses_dlib_onnx(self) -> bool:
        return self.kind == "dlib" and self.dlib_backend == "onnx"

    def resolved(self) -> "EmbedderSpec":
        """For dlib's onnx backend: build (or verify the cached) ONNX graph now and pin its
        SHA-256, so a worker process loads exactly this build; if the build fails, the
        dlib backend, with the reason logged.  Other specs are returned unchanged.

        Resolve once in the parent process (the manifest and the worker then agree on the
        implementation that scores the run)."""
        if not self.uses_dlib_onnx or self.model_sha256:
            return self
        try:
            from igate.identity.dlib_onnx import ensure_onnx

            build = ensure_onnx(cache_dir=self.cache_dir or None)
        except Exception as exc:  # any failure of the fast path falls back to the reference
            log.warning("dlib ONNX build failed, falling back to dlib-bin (identity.dlib.backend=dlib): %s", exc)
            return dataclasses.replace(self, dlib_backend="dlib", model_path="", model_sha256="")
        return dataclasses.replace(self, model_path=build.onnx_path, model_sha256=build.onnx_sha256)

    def manifest_info(self) -> dict[str, Any]:
        """What the run manifest records about the embedder (never a template): the model
        file and its SHA-256 and, for dlib, the implementation that scores the run."""
        from igate.identity.onnx_embedder import sha256_file

        spec = self.resolved()
        if spec.kind != "dlib":
            return {"name": spec.kind, "crop": spec.crop, "model_path": spec.model_path or None,
                    "model_sha256": sha256_file(spec.model_path) if spec.model_path else None}
        from igate.identity.dlib_onnx import BUILDER_VERSION, dlib_model_path

        dat = dlib_model_path()
        info: dict[str, Any] = {"name": "dlib", "crop": spec.crop, "model_path": str(dat),
                                "model_sha256": sha256_file(dat),
                                "implementation": "onnxruntime" if spec.uses_dlib_onnx else "dlib"}
        if spec.uses_dlib_onnx:
            info.update({"onnx_path": spec.model_path or None, "onnx_sha256": spec.model_sha256,
                         "onnx_builder_version": BUILDER_VERSION, "onnx_threads": spec.onnx_threads})
        return info

    def build(self) -> "Embedder":
        """Load the models and return the embedder (slow: model loads)."""
        if self.kind == "dlib":
            from igate.identity.dlib_embedder import DlibEmbedder

            spec = self.resolved()
            if spec.uses_dlib_onnx:
                from igate.identity.dlib_onnx import DlibOnnxEmbedder

                try:
                    return DlibOnnxEmbedder(crop=spec.crop, padded_margin=spec.padded_margin,
                                            threads=spec.onnx_threads, cache_dir=spec.cache_dir or None,
                                            model_sha256=spec.model_sha256)
                except EmbedderModelError as exc:
                    if self.model_sha256:  # pinned by a resolving parent: do not switch silently
                        raise
                    log.warning("dlib ONNX embedder failed to load, falling back to dlib-bin: %s", exc)
            return DlibEmbedder(crop=self.crop, padded_margin=self.padded_margin)
        from igate.identity.onnx_embedder import ArcFaceOnnxEmbedder

        return ArcFaceOnnxEmbedder(
            self.model_path, crop=self.crop, padded_margin=self.padded_margin, model_sha256=self.model_sha256 or None
        )


    def build_cropper(self) -> "Cropper":
        """Only the cheap crop half (for the caller's process; no embedding network loaded)."""
        if self.kind == "dlib":
            from igate.identity.dlib_embedder import DlibCropper

            return DlibCropper(crop=self.crop, padded_margin=self.padded_margin)
        from igate.identity.onnx_embedder import ArcFaceCropper

        return ArcFaceCropper(crop=self.crop, padded_margin=self.padded_margin)

    @property
    def chip_size_px(self) -> int:
        return 150 if self.kind == "dlib" else 112


class Cropper(Protocol):
    """The crop half of an embedder: ``prepare(image_rgb, detection) -> chip``."""

    chip_size_px: int
    crop: str

    def prepare(self, image_rgb: np.ndarray, detection: FaceDetection) -> np.ndarray: ...


class Embedder(abc.ABC):
    """A face embedder: ``prepare`` (cheap, caller's process) + ``embed_chips`` (expensive).

    Attributes every backend sets:
      embedder_id -- stable identifier of the model *and* crop mode (cache key part;
                     e.g. ``dlib_resnet_v1/aligned``); two embedders with equal ids give
                     equal embeddings for equal chips (dlib's two implementations: equal
                     to float32 rounding, max |diff| ~3e-7, see ``dlib_onnx``).
      dim         -- embedding length (dlib 128, ArcFace usually 512).
      chip_size_px -- side of the square RGB uint8 chip ``prepare`` returns.
      crop        -- 'aligned' | 'padded'.
    """

    embedder_id: str
    dim: int
    chip_size_px: int
    crop: str

    @abc.abstractmethod
    def prepare(self, image_rgb: np.ndarray, detection: FaceDetection) -> np.ndarray:
        """(chip_size_px, chip_size_px, 3) uint8 RGB chip for one detection of this image.

        ``image_rgb`` is the full H x W x 3 uint8 RGB frame the detection was made on.
        Raises :class:`CropError` when the detection cannot be cropped.
        """

    @abc.abstractmethod
    def embed_chips(self, chips: np.ndarray) -> np.ndarray:
        """(n, dim) float32 unit-norm embeddings of ``chips`` of shape (n, S, S, 3) uint8 RGB."""

    def embed(self, image_rgb: np.ndarray, detection: FaceDetection) -> np.ndarray:
        """Convenience: prepare + embed one face in this process -> (dim,) unit vector."""
        chip = self.prepare(image_rgb, detection)
        return self.embed_chips(chip[None])[0]

    def check_chips(self, chips: np.ndarray) -> np.ndarray:
        """Validate a chip batch (typed error naming what was expected)."""
        chips = np.asarray(chips)
        s = self.chip_size_px
        if chips.dtype != np.uint8 or chips.ndim != 4 or chips.shape[1:] != (s, s, 3):
            raise CropError(
                f"{self.embedder_id}: chips must be uint8 of shape (n, {s}, {s}, 3), "
                f"got {chips.dtype} {chips.shape}"
            )
        return chips


def l2_normalise(vectors: np.ndarray) -> np.ndarray:
    """Row-wise L2 normalisation to float32 (zero rows raise: a zero embedding is a model fault)."""
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim == 1:
        v = v[None]
    norms = np.linalg.norm(v, axis=1, keepdims=True)
    if not np.all(np.isfinite(v)) or np.any(norms <= 1e-12):
        raise EmbedderModelError("embedding model produced a zero or non-finite vector")
    return (v / norms).astype(np.float32)


def check_image_rgb(image_rgb: np.ndarray, *, name: str = "image_rgb") -> np.ndarray:
    """An H x W x 3 uint8 contiguous array, or a :class:`CropError` saying what was expected."""
    img = np.asarray(image_rgb)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 2 or img.shape[1] < 2:
        raise CropError(f"{name}: expected an H x W x 3 uint8 RGB image, got {img.dtype} {img.shape}")
    return np.ascontiguousarray(img)
