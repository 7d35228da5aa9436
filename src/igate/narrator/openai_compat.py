"""An OpenAI-compatible ``/v1/chat/completions`` endpoint (e.g. Ollama, llama-server).

Standard library only (``urllib``): no new dependency.  Environment proxies are
ignored (a loopback model must not be routed through ``http_proxy``).  The
request's socket timeout is the time left to the deadline, and the deadline is
checked again once the reply is read.
"""

from __future__ import annotations

import json
import socket
import urllib.error
import urllib.request
from typing import Any

from igate.narrator.backend import Deadline, parse_backend_spec
from igate.narrator.errors import BackendError, BackendTimeout
from igate.narrator.phrasing import Phrasebook

#: A chat reply for one sentence is ~1 kB; anything past this is not a reply.
MAX_REPLY_BYTES = 1 << 20
_MIN_TIMEOUT_S = 0.001


def chat_completions_url(url: str) -> str:
    """``http://h:p`` → ``http://h:p/v1/chat/completions``; ``.../v1`` → ``.../v1/chat/completions``."""
    u = url.rstrip("/")
    if u.endswith("/chat/completions"):
        return u
    if u.endswith("/v1"):
        return u + "/chat/completions"
    return u + "/v1/chat/completions"


class OpenAICompatBackend:
    is_model = True
    #: generate() takes ``constraint=``: sent as ``response_format`` (a JSON schema of enums).
    supports_constraint = True

    def __init__(self, url: str, *, model: str = "") -> None:
        parse_backend_spec("openai:" + url)  # validates the scheme; raises BackendSpecError
        self.url = chat_completions_url(url)
        self.model = model
        self.name = f"openai:{url}"
        self._opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))

    def load(self) -> None:
        # Nothing to load; an unreachable server shows up as a BackendError per call.
        return None

    def generate(
        self,
        messages: list[dict[str, str]],
        *,
        max_tokens: int,
        deadline: Deadline,
        constraint: Phrasebook | None = None,
    ) -> str:
        payload: dict[str, Any] = {
            "messages": messages,
            "max_tokens": int(max_tokens),
            "temperature": 0.0,
            "stream": False,
        }
        if self.model:
            payload["model"] = self.model
        if constraint is not None:
            # Structured output (llama-server, Ollama, vLLM, OpenAI): the reply is a JSON object
            # whose slots are enums of true clauses; a server that ignores it fails Phrasebook.parse.
            payload["response_format"] = constraint.response_format()
        req = urllib.request.Request(
            self.url,
            data=json.dumps(payload).encode("utf-8"),
            headers={"Content-Type": "application/json", "Accept": "application/json"},
            method="POST",
        )
        timeout_s = max(_MIN_TIMEOUT_S, deadline.remaining_s())
        try:
            with self._opener.open(req, timeout=timeout_s) as resp:
                body = resp.read(MAX_REPLY_BYTES + 1)
        except urllib.error.HTTPError as e:
            raise BackendError(f"{self.name}: HTTP {e.code} {e.reason}") from None
        except (TimeoutError, socket.timeout):
            raise BackendTimeout(f"{self.name}: no reply within {timeout_s:.3f} s") from None
        except urllib.error.URLError as e:
            if isinstance(e.reason, (TimeoutError, socket.timeout)):
                raise BackendTimeout(f"{self.name}: no reply within {timeout_s:.3f} s") from None
            raise BackendError(f"{self.name}: cannot reach the server: {e.reason}") from None
        except (OSError, ValueError) as e:  # connection reset, bad status line, ...
            raise BackendError(f"{self.name}: request failed: {e}") from None
        if deadline.expired():
            raise BackendTimeout(f"{self.name}: the reply arrived after the deadline")
        if len(body) > MAX_REPLY_BYTES:
            raise BackendError(f"{self.name}: reply larger than {MAX_REPLY_BYTES} bytes")
        try:
            data = json.loads(body.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise BackendError(f"{self.name}: malformed JSON reply: {e}") from None
        try:
            content = data["choices"][0]["message"]["content"]
        except (KeyError, IndexError, TypeError):
            raise BackendError(
                f"{self.name}: reply has no choices[0].message.content (keys: "
                f"{sorted(data) if isinstance(data, dict) else type(data).__name__})"
            ) from None
        if not isinstance(content, str):
            raise BackendError(f"{self.name}: choices[0].message.content is {type(content).__name__}, not text")
        return content

    def close(self) -> None:
        return None
