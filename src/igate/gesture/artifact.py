"""The SVM artifact: fitted parameters in an ``.npz``, never a pickle.

File layout (``ARTIFACT_SCHEMA`` = "igate.svm/1"), one ``.npz`` (zip of ``.npy``):

===================  =====================================================
``scaler_mean``      (d,) float64, StandardScaler ``mean_``
``scaler_scale``     (d,) float64, StandardScaler ``scale_``
``support_vectors``  (n_sv, d) float64, in standardised space
``dual_coef``        (k-1, n_sv) float64, libsvm sign convention
``intercept``        (k(k-1)/2,) float64, ``-rho`` per pair (libsvm convention)
``gamma``            () float64, the resolved RBF gamma
``classes``          (k,) unicode
``n_support``        (k,) int64
``metadata_json``    () unicode: JSON object, see below
===================  =====================================================

Metadata: ``schema``, ``feature_variant``, ``feature_dim``, ``mirror_left``,
``classes``, ``training_data_sha256`` (of the feature matrix and labels),
``params_sha256`` (of the arrays above, checked on load), library versions, and
whatever the trainer adds (held-out accuracy, split seed, C, ...).

The file's own SHA-256 is returned by :func:`save_artifact`, written next to it as
``<file>.sha256`` (``sha256sum`` format) and goes into every run's manifest;
``load_artifact(expected_sha256=...)`` pins it (``--model-sha256``).  Loading hashes
the bytes once and parses those same bytes (no check-then-read race), with
``allow_pickle=False`` always; a pickle file is recognised by its first byte and
refused before any parsing.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import platform
import re
import zipfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from igate.errors import UserError
from igate.gesture.features import FEATURE_DIMS
from igate.gesture.svm import SvmError, SvmModel, SvmParams

ARTIFACT_SCHEMA = "igate.svm/1"
_PARAM_KEYS = ("scaler_mean", "scaler_scale", "support_vectors", "dual_coef", "intercept", "gamma", "classes", "n_support")
_HEX64 = re.compile(r"^[0-9a-f]{64}$")
# Bound on what loading may allocate: the arrays' uncompressed sizes as the archive declares
# them (zipfile never inflates a member past its declared size).  64 MiB is ~100x the largest
# model we train (2,000 support vectors x 63 features x 8 B = 1 MB); a 1.5 MB file once
# declared a 1.5 GB array.
MAX_ARTIFACT_ARRAY_BYTES = 64 << 20


class ArtifactError(UserError, ValueError):
    """An SVM artifact that cannot be used: missing, corrupt, a pickle, or not the expected one."""


def sha256_file(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def hash_training_data(X: np.ndarray, y: Any) -> str:
    """SHA-256 over the float64 feature matrix (shape + bytes) and the labels (UTF-8, NUL-joined)."""
    Xa = np.ascontiguousarray(np.asarray(X, dtype=np.float64))
    h = hashlib.sha256()
    h.update(repr(Xa.shape).encode())
    h.update(Xa.tobytes())
    h.update("\0".join(str(v) for v in np.asarray(y).tolist()).encode("utf-8"))
    return h.hexdigest()


def _params_sha256(arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in _PARAM_KEYS:
        a = np.asarray(arrays[k])
        if a.dtype.kind == "U":
            b = "\0".join(a.reshape(-1).tolist()).encode("utf-8")
        else:
            b = np.ascontiguousarray(a.astype(a.dtype.newbyteorder("<"), copy=False)).tobytes()
        h.update(k.encode() + b"\0" + repr(a.shape).encode() + b"\0" + a.dtype.kind.encode() + b"\0" + b)
    return h.hexdigest()


def library_versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "numpy": np.__version__}
    for mod in ("sklearn", "mediapipe"):
        try:
            m = __import__(mod)
            out["scikit-learn" if mod == "sklearn" else mod] = str(getattr(m, "__version__", "?"))
        except Exception:  # pragma: no cover - optional at load time
            pass
    return out


def save_artifact(path: str | os.PathLike[str], model: SvmModel, *, metadata: Mapping[str, Any]) -> str:
    """Write ``model`` + ``metadata`` to ``path`` (.npz), atomically; return the file's SHA-256.

    ``metadata`` must name ``feature_variant``; ``feature_dim``, ``classes``,
    ``params_sha256``, ``schema`` and library versions are filled in (and checked).
    """
    if not isinstance(model, SvmModel):
        raise ArtifactError(f"save_artifact: expected an SvmModel, got {type(model).__name__}")
    meta = dict(metadata)
    variant = meta.get("feature_variant")
    if variant not in FEATURE_DIMS:
        raise ArtifactError(f"save_artifact: metadata['feature_variant'] must be one of {sorted(FEATURE_DIMS)}, got {variant!r}")
    if FEATURE_DIMS[variant] != model.n_features:
        raise ArtifactError(
            f"save_artifact: feature variant {variant!r} has {FEATURE_DIMS[variant]} features, the model {model.n_features}"
        )
    arrays = model.params.as_arrays()
    meta.update(
        schema=ARTIFACT_SCHEMA,
        feature_dim=int(model.n_features),
        classes=[str(c) for c in model.classes],
        mirror_left=bool(meta.get("mirror_left", False)),
        params_sha256=_params_sha256(arrays),
    )
    meta.setdefault("library_versions", library_versions())
    try:
        meta_json = json.dumps(meta, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ArtifactError(f"save_artifact: metadata is not JSON-serialisable: {e}") from None
    p = Path(path)
    if p.suffix != ".npz":
        raise ArtifactError(f"save_artifact: {str(p)!r}: the artifact file name must end in .npz")
    p.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez(buf, metadata_json=np.array(meta_json), **arrays)
    data = buf.getvalue()
    digest = hashlib.sha256(data).hexdigest()
    tmp = p.with_name(p.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, p)
    sidecar = p.with_name(p.name + ".sha256")
    sidecar.write_text(f"{digest}  {p.name}\n", encoding="utf-8")
    return digest


def model_vocabulary() -> tuple[str, ...]:
    """The labels a model may decode: every label :mod:`igate.gesture.labels` defines
    (the seven commands and any non-command answer it adds), except ``NONE`` ("no hand
    was read" is never a class).  Read from the module, not listed here, so a label
    added to the vocabulary is accepted without touching this file."""
    from igate.gesture import labels  # noqa: PLC0415

    out: list[str] = []
    for key, value in vars(labels).items():
        if key.startswith("_") or not key.isupper():  # the module's public constants only
            continue
        items = value if isinstance(value, (tuple, frozenset)) else (value,) if isinstance(value, str) else ()
        for v in items:
            if isinstance(v, str) and v != labels.NONE and v not in out:
                out.append(v)
    return tuple(out)


def _check_class_labels(name: str, classes: np.ndarray) -> None:
    """Issue 18 item 5: a class outside the vocabulary (``"EVIL"``) passed every hash check and
    crashed the flight loop at its first reading; it is refused here, before arming."""
    vocab = model_vocabulary()
    if classes.ndim != 1 or classes.dtype.kind not in "US":
        raise ArtifactError(f"SVM artifact {name!r}: classes must be a 1-D array of label strings, "
                            f"got dtype {classes.dtype} shape {classes.shape}")
    bad = [str(c) for c in classes.tolist() if str(c) not in vocab]
    if bad:
        raise ArtifactError(f"SVM artifact {name!r}: class label(s) {', '.join(map(repr, bad))} not in the "
                            f"gesture vocabulary; expected labels from {', '.join(vocab)}")


def load_artifact(
    path: str | os.PathLike[str],
    *,
    expected_sha256: str | None = None,
    expected_variant: str | None = None,
) -> tuple[SvmModel, dict[str, Any]]:
    """Load and verify an artifact; return ``(SvmModel, metadata)`` (metadata gains ``sha256``).

    Raises :class:`ArtifactError` for: a missing/unreadable file, a pickle, a corrupt
    archive, a SHA-256 different from ``expected_sha256`` or from the ``.sha256``
    sidecar, a wrong schema, a feature variant other than ``expected_variant``, a
    feature dimension that does not match the variant, or parameters that were edited
    (``params_sha256``) or are inconsistent.
    """
    p = Path(path)
    name = str(p)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise ArtifactError(f"SVM artifact {name!r}: cannot read ({e.strerror})") from None
    digest = hashlib.sha256(data).hexdigest()
    if expected_sha256:
        want = expected_sha256.strip().lower()
        if not _HEX64.match(want):
            raise ArtifactError(f"expected SHA-256 {expected_sha256!r} is not 64 hex digits")
        if digest != want:
            raise ArtifactError(f"SVM artifact {name!r}: SHA-256 {digest} does not match the pinned {want}; refusing to load")
    sidecar = p.with_name(p.name + ".sha256")
    if sidecar.is_file():
        recorded = sidecar.read_text(encoding="utf-8", errors="replace").split()
        if recorded and recorded[0].lower() != digest:
            raise ArtifactError(
                f"SVM artifact {name!r}: SHA-256 {digest} differs from the one recorded at save time in "
                f"{sidecar.name} ({recorded[0]}); the file was modified"
            )
    if data[:1] == b"\x80" or data[:2] in (b"(d", b"(l", b"}q", b"]q"):
        raise ArtifactError(f"SVM artifact {name!r} is a Python pickle; pickles are never loaded (expected an igate .npz)")
    if data[:4] != b"PK\x03\x04":
        raise ArtifactError(f"SVM artifact {name!r} is not an .npz archive (bad magic {data[:4]!r})")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            members = {i.filename: i.file_size for i in z.infolist()}
    except (zipfile.BadZipFile, OSError, EOFError) as e:
        raise ArtifactError(f"SVM artifact {name!r} is corrupt: {e}") from None
    wanted = {f"{k}.npy" for k in (*_PARAM_KEYS, "metadata_json")}
    extra = sorted(set(members) - wanted)
    if extra:
        raise ArtifactError(f"SVM artifact {name!r}: unexpected member(s) {extra[:5]}; an {ARTIFACT_SCHEMA} file holds "
                            f"only {', '.join(sorted(wanted))}")
    total = sum(members.values())
    if total > MAX_ARTIFACT_ARRAY_BYTES:
        raise ArtifactError(f"SVM artifact {name!r}: its arrays declare {total} bytes uncompressed; "
                            f"refusing more than {MAX_ARTIFACT_ARRAY_BYTES}")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except ValueError as e:  # object arrays (pickled content) land here with allow_pickle=False
        raise ArtifactError(f"SVM artifact {name!r}: refused: {e}") from None
    except (zipfile.BadZipFile, OSError, EOFError, KeyError) as e:
        raise ArtifactError(f"SVM artifact {name!r} is corrupt: {e}") from None
    missing = [k for k in (*_PARAM_KEYS, "metadata_json") if k not in arrays]
    if missing:
        raise ArtifactError(f"SVM artifact {name!r}: missing arrays {missing}; not an {ARTIFACT_SCHEMA} file")
    try:
        meta = json.loads(str(arrays["metadata_json"][()]))
    except (ValueError, TypeError) as e:
        raise ArtifactError(f"SVM artifact {name!r}: metadata is not valid JSON: {e}") from None
    if not isinstance(meta, dict) or meta.get("schema") != ARTIFACT_SCHEMA:
        got = meta.get("schema") if isinstance(meta, dict) else type(meta).__name__
        raise ArtifactError(f"SVM artifact {name!r}: schema {got!r}, expected {ARTIFACT_SCHEMA!r}")
    variant = meta.get("feature_variant")
    if not isinstance(variant, str) or variant not in FEATURE_DIMS:
        raise ArtifactError(f"SVM artifact {name!r}: unknown feature variant {variant!r}; "
                            f"expected one of {sorted(FEATURE_DIMS)}")
    if not isinstance(meta.get("mirror_left", False), bool):  # "false" is a true string
        raise ArtifactError(f"SVM artifact {name!r}: metadata mirror_left {meta.get('mirror_left')!r}; "
                            "expected true or false (a JSON boolean)")
    if expected_variant is not None and variant != expected_variant:
        raise ArtifactError(
            f"SVM artifact {name!r} was trained on feature variant {variant!r}, but {expected_variant!r} was expected"
        )
    dim = arrays["scaler_mean"].shape[0] if arrays["scaler_mean"].ndim == 1 else -1
    if meta.get("feature_dim") != FEATURE_DIMS[variant] or dim != FEATURE_DIMS[variant]:
        raise ArtifactError(
            f"SVM artifact {name!r}: feature dimension mismatch: variant {variant!r} needs {FEATURE_DIMS[variant]}, "
            f"metadata says {meta.get('feature_dim')!r}, parameters have {dim}"
        )
    if _params_sha256(arrays) != meta.get("params_sha256"):
        raise ArtifactError(f"SVM artifact {name!r}: parameters do not match their recorded params_sha256 (edited?)")
    _check_class_labels(name, arrays["classes"])
    try:
        model = SvmModel(
            SvmParams(
                scaler_mean=arrays["scaler_mean"],
                scaler_scale=arrays["scaler_scale"],
                support_vectors=arrays["support_vectors"],
                dual_coef=arrays["dual_coef"],
                intercept=arrays["intercept"],
                gamma=float(arrays["gamma"]),
                classes=arrays["classes"],
                n_support=arrays["n_support"],
            )
        )
    except (SvmError, TypeError, ValueError) as e:
        raise ArtifactError(f"SVM artifact {name!r}: {e}") from None
    meta["sha256"] = digest
    return model, meta
