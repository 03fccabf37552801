"""A real OpenAI-compatible chat-completions server on 127.0.0.1, scripted reply by reply.

Tests point a real client (LiteLLM, the OpenAI SDK) at :attr:`OpenAIServer.url` + ``"/v1"`` and
queue what the "model" should do next: answer some text, fail with an HTTP status (to simulate
429/5xx/401) or stall (to simulate a timeout). Every request body and its headers are recorded.

Example:
    >>> with OpenAIServer() as server:  # doctest: +SKIP
    ...     server.enqueue("x = 1", Reply.error(500), Reply.stall(5.0))
    ...     backend = LiteLLMBackend("openai/test-model", api_base=server.url + "/v1", api_key="sk-test-1")
"""

from __future__ import annotations

import json
import socketserver
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

CHAT_PATHS = ("/v1/chat/completions", "/chat/completions")


@dataclass(frozen=True)
class Reply:
    """One scripted server reply.

    Attributes:
        text: the assistant message content for a 200 answer.
        status: HTTP status; anything but 200 sends an OpenAI-style error body.
        message: the error message for non-200 replies.
        delay_s: seconds to wait before answering (longer than the client timeout = a timeout).
        finish_reason: reported stop reason of a 200 answer.
        headers: extra response headers (e.g. ``{"Retry-After": "1"}`` on a 429).
        raw_body: if set, sent verbatim instead of a JSON answer (a malformed 200 body).
        trickle_interval_s: if > 0, the body is sent one byte at a time, this many seconds apart
            (a server that keeps every read alive but never finishes in time).
        body_bytes: if > 0, a 200 answer whose content is this many bytes, generated while it is
            sent (64 KiB at a time; the server never holds it); ``OpenAIServer.body_bytes_sent``
            counts what the client accepted before it hung up.
        content_encoding: a ``Content-Encoding`` header to send with the body (a gzip bomb).
        announce_length: whether a generated body is sent with its ``Content-Length``.
    """

    text: str = ""
    status: int = 200
    message: str = ""
    delay_s: float = 0.0
    finish_reason: str = "stop"
    headers: tuple[tuple[str, str], ...] = ()
    raw_body: bytes | None = None
    trickle_interval_s: float = 0.0
    body_bytes: int = 0
    content_encoding: str | None = None
    announce_length: bool = True

    @classmethod
    def oversize(cls, body_bytes: int, *, announce_length: bool = True) -> Reply:
        """A 200 answer of ``body_bytes`` bytes (e.g. 100 MB), sent as fast as the client reads.

        Without ``announce_length`` no ``Content-Length`` is sent: the body runs until the server
        closes the connection, so only counting what arrives can stop it.
        """
        return cls(body_bytes=body_bytes, announce_length=announce_length)

    @classmethod
    def gzip_bomb(cls, decoded_bytes: int = 100 * 2**20) -> Reply:
        """A 200 answer sent gzip-compressed (a few hundred KB that decode to ``decoded_bytes``)."""
        return cls(body_bytes=decoded_bytes, content_encoding="gzip")

    @classmethod
    def trickle(cls, interval_s: float, text: str = "x = 1") -> Reply:
        """A 200 answer sent one byte every ``interval_s`` seconds."""
        return cls(text=text, trickle_interval_s=interval_s)

    @classmethod
    def error(cls, status: int, message: str | None = None) -> Reply:
        return cls(status=status, message=message or f"scripted HTTP {status}")

    @classmethod
    def rate_limited(cls, retry_after_s: float | str) -> Reply:
        """A 429 that asks the client to wait ``retry_after_s`` seconds (``Retry-After`` header)."""
        return cls(status=429, message="scripted rate limit", headers=(("Retry-After", str(retry_after_s)),))

    @classmethod
    def malformed(cls, body: bytes = b'{"choices": [{"message": ') -> Reply:
        """HTTP 200 whose body is not a chat completion (truncated JSON by default)."""
        return cls(raw_body=body)

    @classmethod
    def stall(cls, delay_s: float, text: str = "too late") -> Reply:
        return cls(text=text, delay_s=delay_s)


@dataclass(frozen=True)
class RecordedRequest:
    """A request as the server received it (headers lower-cased)."""

    method: str
    path: str
    headers: dict[str, str]
    body: dict[str, Any] = field(default_factory=dict)
    received_at: float = field(default_factory=time.monotonic)
    """``time.monotonic()`` when the request arrived (to measure client backoff)."""

    @property
    def messages(self) -> list[dict[str, Any]]:
        return list(self.body.get("messages", []))


def _words(text: Any) -> int:
    return len(text.split()) if isinstance(text, str) else 0


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive, as real providers do; every reply sets Content-Length
    server: _HTTPServer

    def log_message(self, format: str, *args: Any) -> None:  # keep test output clean
        pass

    def _send_json(self, status: int, payload: dict[str, Any] | bytes,
                   headers: tuple[tuple[str, str], ...] = (), trickle_interval_s: float = 0.0) -> None:
        data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        for name, value in headers:
            self.send_header(name, value)
        self.end_headers()
        if trickle_interval_s <= 0:
            self.wfile.write(data)
            return
        for i in range(len(data)):
            self.wfile.write(data[i:i + 1])
            self.wfile.flush()
            if self.server.owner._stopping.wait(trickle_interval_s):
                return
        self.server.owner.trickles_finished += 1

    def _send_generated(self, reply: Reply) -> None:
        """A chat completion whose content is ``reply.body_bytes`` of ``x``, produced chunk by chunk."""
        import zlib

        head = (b'{"id": "chatcmpl-big", "object": "chat.completion", "created": 0, "model": "test-model", '
                b'"choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": "')
        tail = b'"}}], "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2}}'
        chunk, full, rest = b"x" * 65536, reply.body_bytes // 65536, reply.body_bytes % 65536
        pieces = [head, *([chunk] * full), b"x" * rest, tail]
        if reply.content_encoding == "gzip":
            packer = zlib.compressobj(9, zlib.DEFLATED, 31)
            pieces = [packer.compress(p) for p in pieces] + [packer.flush()]
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        if reply.announce_length:
            self.send_header("Content-Length", str(sum(len(p) for p in pieces)))
        else:  # no length: the body ends when the server closes the connection
            self.send_header("Connection", "close")
            self.close_connection = True
        if reply.content_encoding:
            self.send_header("Content-Encoding", reply.content_encoding)
        self.end_headers()
        owner = self.server.owner
        for piece in pieces:
            self.wfile.write(piece)
            owner.body_bytes_sent += len(piece)

    def do_GET(self) -> None:
        self._send_json(404, {"error": {"message": f"no route GET {self.path}", "type": "not_found"}})

    def do_POST(self) -> None:
        length = int(self.headers.get("Content-Length") or 0)
        raw = self.rfile.read(length) if length else b""
        try:
            body = json.loads(raw or b"{}")
        except json.JSONDecodeError:
            body = {"_unparsable": raw.decode("utf-8", "replace")}
        owner = self.server.owner
        path = self.path.split("?", 1)[0]
        owner._record(RecordedRequest("POST", path, {k.lower(): v for k, v in self.headers.items()}, body))
        if path not in CHAT_PATHS:
            self._send_json(404, {"error": {"message": f"no route POST {path}", "type": "not_found"}})
            return
        reply = owner._next_reply()
        if reply is None:
            # 400 on purpose: it is permanent, so a client fails at once with this message instead
            # of retrying into an empty queue.
            self._send_json(400, {"error": {"message": "openai_server: no scripted reply left",
                                            "type": "invalid_request_error"}})
            return
        if reply.delay_s > 0 and owner._stopping.wait(reply.delay_s):
            return  # server shutting down; the client has long given up
        try:
            if reply.status != 200:
                self._send_json(reply.status, {"error": {"message": reply.message, "type": "scripted_error",
                                                         "code": reply.status}}, reply.headers)
            elif reply.raw_body is not None:
                self._send_json(200, reply.raw_body, reply.headers)
            elif reply.body_bytes > 0:
                self._send_generated(reply)
            else:
                self._send_json(200, owner._completion(body, reply), trickle_interval_s=reply.trickle_interval_s)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client timed out and hung up, which is the point of a stall


class _HTTPServer(ThreadingHTTPServer):
    daemon_threads = True
    owner: OpenAIServer

    def server_bind(self) -> None:
        # HTTPServer.server_bind calls socket.getfqdn(), a reverse DNS lookup that can hang for
        # seconds without a network; the name is never used here.
        socketserver.TCPServer.server_bind(self)
        self.server_name, self.server_port = self.server_address[:2]


class OpenAIServer:
    """OpenAI-compatible ``POST /v1/chat/completions`` on ``127.0.0.1:<ephemeral port>``.

    Attributes:
        url: ``"http://127.0.0.1:<port>"`` (append ``"/v1"`` for an OpenAI ``api_base``).
        requests: every request received, oldest first.
    """

    def __init__(self) -> None:
        self._replies: deque[Reply] = deque()
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self.requests: list[RecordedRequest] = []
        self._httpd: _HTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._counter = 0
        #: Trickled answers sent to their last byte (a client that gave up leaves this at 0).
        self.trickles_finished = 0
        self.body_bytes_sent = 0

    # -- lifecycle --------------------------------------------------------------------------------

    def start(self) -> OpenAIServer:
        httpd = _HTTPServer(("127.0.0.1", 0), _Handler)
        httpd.owner = self
        self._httpd = httpd
        self._thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05},
                                        name="openai-test-server", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stopping.set()  # wakes stalled handlers
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> OpenAIServer:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    @property
    def url(self) -> str:
        if self._httpd is None:
            raise RuntimeError("server not started")
        host, port = self._httpd.server_address[:2]
        return f"http://{host}:{port}"

    # -- scripting --------------------------------------------------------------------------------

    def enqueue(self, *replies: str | Reply) -> None:
        """Queue replies, answered in order; a plain string is a 200 answer with that text."""
        with self._lock:
            self._replies.extend(Reply(text=r) if isinstance(r, str) else r for r in replies)

    @property
    def pending(self) -> int:
        """Replies queued but not yet used."""
        with self._lock:
            return len(self._replies)

    @property
    def chat_requests(self) -> list[RecordedRequest]:
        """Recorded requests to the chat-completions route only."""
        with self._lock:
            return [r for r in self.requests if r.path in CHAT_PATHS]

    # -- used by the handler ----------------------------------------------------------------------

    def _record(self, request: RecordedRequest) -> None:
        with self._lock:
            self.requests.append(request)

    def _next_reply(self) -> Reply | None:
        with self._lock:
            return self._replies.popleft() if self._replies else None

    def _completion(self, body: dict[str, Any], reply: Reply) -> dict[str, Any]:
        with self._lock:
            self._counter += 1
            number = self._counter
        # Deterministic token counts (words), so tests can assert exact usage.
        prompt_tokens = sum(_words(m.get("content")) for m in body.get("messages", []) if isinstance(m, dict))
        completion_tokens = _words(reply.text)
        return {
            "id": f"chatcmpl-test-{number}",
            "object": "chat.completion",
            "created": int(time.time()),
            "model": body.get("model", "unknown"),
            "system_fingerprint": "fp_test",
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": reply.text},
                    "logprobs": None,
                    "finish_reason": reply.finish_reason,
                }
            ],
            "usage": {
                "prompt_tokens": prompt_tokens,
                "completion_tokens": completion_tokens,
                "total_tokens": prompt_tokens + completion_tokens,
            },
        }
