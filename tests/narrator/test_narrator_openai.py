"""The OpenAI-compatible backend against a real HTTP server on 127.0.0.1 (port 0)."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from igate.clock import SystemClock
from igate.narrator import BackendError, BackendSpecError, BackendTimeout, Deadline, Narrator
from igate.narrator.openai_compat import OpenAICompatBackend, chat_completions_url

RELEASE_S = 10.0  # the slow handler gives up after this, so a failing test cannot hang


class _Handler(BaseHTTPRequestHandler):
    def log_message(self, *args):  # keep pytest output clean
        pass

    def _reply(self, code: int, body: bytes, ctype: str = "application/json") -> None:
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def do_POST(self):
        length = int(self.headers.get("Content-Length", "0"))
        req = json.loads(self.rfile.read(length))
        srv = self.server
        srv.requests.append((self.path, req))
        kind = self.path.split("/")[1]
        if kind == "slow":
            srv.release.wait(RELEASE_S)
            kind = "ok"
        if kind == "ok":
            body = {"choices": [{"index": 0, "message": {"role": "assistant", "content": srv.content}}]}
            self._reply(200, json.dumps(body).encode())
        elif kind == "err500":
            self._reply(500, b'{"error": "boom"}')
        elif kind == "badjson":
            self._reply(200, b'{"choices": [ {"message": ')
        elif kind == "nochoices":
            self._reply(200, b'{"object": "chat.completion"}')
        else:
            self._reply(404, b"{}")


@pytest.fixture
def server():
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    srv.daemon_threads = True
    srv.requests = []
    srv.release = threading.Event()
    srv.content = "The drone hovers because the operator is not verified."
    t = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05}, name="fake-openai", daemon=True)
    t.start()
    yield srv
    srv.release.set()
    srv.shutdown()
    srv.server_close()
    t.join(5)


def _base(srv, kind: str) -> str:
    return f"http://127.0.0.1:{srv.server_address[1]}/{kind}"


def _deadline(s: float) -> Deadline:
    c = SystemClock()
    return Deadline(c, c.now() + s)


def test_url_forms():
    assert chat_completions_url("http://h:1") == "http://h:1/v1/chat/completions"
    assert chat_completions_url("http://h:1/v1/") == "http://h:1/v1/chat/completions"
    assert chat_completions_url("http://h:1/v1/chat/completions") == "http://h:1/v1/chat/completions"
    for bad in ("ftp://h/x", "file:///etc/passwd", "127.0.0.1:11434", "http://"):
        with pytest.raises(BackendSpecError):
            OpenAICompatBackend(bad)


def test_ok_reply_and_request_shape(server):
    b = OpenAICompatBackend(_base(server, "ok"), model="qwen2.5:0.5b")
    msgs = [{"role": "system", "content": "s"}, {"role": "user", "content": "u"}]
    assert b.generate(msgs, max_tokens=48, deadline=_deadline(10)) == server.content
    path, req = server.requests[0]
    assert path == "/ok/v1/chat/completions"
    assert req["messages"] == msgs and req["max_tokens"] == 48 and req["model"] == "qwen2.5:0.5b"
    assert req["stream"] is False and req["temperature"] == 0.0


def test_timeout(server):
    b = OpenAICompatBackend(_base(server, "slow"))
    with pytest.raises(BackendTimeout):
        b.generate([{"role": "user", "content": "x"}], max_tokens=8, deadline=_deadline(0.3))


def test_http_500(server):
    with pytest.raises(BackendError, match="HTTP 500"):
        OpenAICompatBackend(_base(server, "err500")).generate([], max_tokens=8, deadline=_deadline(10))


def test_malformed_json(server):
    with pytest.raises(BackendError, match="malformed JSON"):
        OpenAICompatBackend(_base(server, "badjson")).generate([], max_tokens=8, deadline=_deadline(10))


def test_reply_without_choices(server):
    with pytest.raises(BackendError, match="no choices"):
        OpenAICompatBackend(_base(server, "nochoices")).generate([], max_tokens=8, deadline=_deadline(10))


def test_connection_refused_is_a_backend_error():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    with pytest.raises(BackendError):
        OpenAICompatBackend(f"http://127.0.0.1:{port}").generate([], max_tokens=8, deadline=_deadline(5))


def test_narrator_logs_true_sentences_and_replaces_false_ones(server, sink, make_facts):
    """Free text (constrained=False): the fact guard alone decides."""
    with Narrator(sink=sink, backend=f"openai:{_base(server, 'ok')}", clock=SystemClock(), deadline_s=10,
                  constrained=False) as n:
        n.observe(make_facts(battery_pct=94))
        (ok,) = sink.wait_for(1)
        server.content = "Battery low at 94%, so the drone hovers."
        n.observe(make_facts(battery_pct=94, mode="SEARCH"))
        rows = sink.wait_for(2)
    assert ok["source"] == "model" and ok["sentence"] == "The drone hovers because the operator is not verified."
    bad = rows[1]
    assert bad["source"] == "template" and bad["guard_rejected"] is True
    assert bad["guard_reason"].startswith("low_battery_claim") and "Battery low at 94%" in bad["guard_reason"]
    assert "searching" not in bad["sentence"] and "search sweep" in bad["sentence"]
    assert n.stats().guard_rejections == 1 and n.stats().model_sentences == 1


@pytest.mark.parametrize("kind,column", [("err500", "backend_error"), ("badjson", "backend_error"), ("slow", "timeout")])
def test_narrator_logs_the_template_on_failures(server, sink, make_facts, kind, column):
    deadline_s = 0.3 if kind == "slow" else 10.0
    with Narrator(sink=sink, backend=f"openai:{_base(server, kind)}", clock=SystemClock(), deadline_s=deadline_s) as n:
        n.observe(make_facts())
        (row,) = sink.wait_for(1)
        server.release.set()
    assert row["source"] == "template" and row["guard_reason"].startswith(column)
    assert row["timed_out"] is (kind == "slow") and row["guard_rejected"] is False
    st = n.stats()
    assert (st.timeouts, st.backend_errors) == ((1, 0) if kind == "slow" else (0, 1))


def test_constrained_request_sends_a_json_schema_and_reads_the_slots_back(server, sink, make_facts):
    from igate.narrator.phrasing import phrasebook

    f = make_facts(battery_pct=94)
    book = phrasebook(f)
    server.content = json.dumps({"what": book.what[-1], "why": book.why[0], "detail": book.detail[-1]})
    with Narrator(sink=sink, backend=f"openai:{_base(server, 'ok')}", clock=SystemClock(), deadline_s=10) as n:
        n.observe(f)
        (row,) = sink.wait_for(1)
        # A server that ignores response_format and writes free text: rejected, template logged.
        server.content = "The drone hovers over the runway."
        n.observe(make_facts(battery_pct=94, mode="SEARCH"))
        rows = sink.wait_for(2)
    _, req = server.requests[0]
    schema = req["response_format"]["json_schema"]["schema"]
    assert req["response_format"]["type"] == "json_schema"
    assert schema["properties"]["what"]["enum"] == list(book.what) and schema["required"] == ["what", "why", "detail"]
    assert row["source"] == "model"
    assert row["sentence"] == book.render(book.what[-1], book.why[0], book.detail[-1])
    bad = rows[1]
    assert bad["source"] == "template" and bad["guard_rejected"] is True
    assert bad["guard_reason"].startswith("constraint:") and "runway" in bad["guard_reason"]
