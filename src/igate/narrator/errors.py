"""The narrator's errors.

User errors (a malformed backend spec, invalid facts, a model that is missing or
fails its SHA-256 pin) subclass :class:`igate.errors.UserError`.  Generation
failures at run time (:class:`BackendError`, :class:`BackendTimeout`) never reach
control: the worker catches them, counts them and logs the template instead.
"""

from __future__ import annotations

from igate.errors import UserError


class NarratorError(UserError):
    """Any user-caused narrator error."""


class FactsError(NarratorError, ValueError):
    """A decision summary with a missing, mistyped or out-of-vocabulary field."""


class BackendSpecError(NarratorError, ValueError):
    """A backend spec that is not 'template', 'embedded', 'gguf:PATH' or 'openai:URL'."""


class ModelUnavailable(NarratorError):
    """No usable model: not installed, file missing, SHA-256 mismatch, or load failure.

    The narrator falls back to the template (logged once); it never stops the run.
    """


class BackendError(RuntimeError):
    """A generation failed (HTTP error, malformed reply, runtime error)."""


class BackendTimeout(BackendError):
    """The deadline expired before the backend produced a sentence."""

    def __init__(self, message: str, *, partial_text: str = "") -> None:
        super().__init__(message)
        self.partial_text = partial_text
