"""A stand-in chat-completions server on loopback, for the tests and the stress suite.

:class:`StubChatServer` (standard library ``http.server`` in a thread, bound to
127.0.0.1 on a free port) answers ``POST /v1/chat/completions`` by playing a
script of :class:`Behaviour` -- one per HTTP request, the last one repeated:
a reply (any text as the message content), a delay before it, an HTTP error
status (with ``Retry-After``), a dropped connection, an oversize body, a
refusal of ``response_format``, a redirect (``Location`` = the content), a
reply or error body quoting the key it was sent (``{key}`` in the content),
an answer trickled one byte every ``delay`` seconds, or a raw body (the
content as the whole HTTP body, e.g. JSON nested too deeply).  It plays a
model server that is slow, failing, rate-limited, hostile or returning
prose; it never leaves this machine.  GET requests are recorded and
answered the same way (a client that followed a redirect would send one).
``python -m svmpc.tasks.stub_chat_server --reply TEXT`` serves one fixed
reply, for a dry run of a ``--planner-url`` command without a model.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Sequence

REPLY, STATUS, DROP, OVERSIZE, NO_STRUCTURED = "reply", "status", "drop", "oversize", "no_structured"
REDIRECT, ECHO_KEY, TRICKLE, RAW = "redirect", "echo_key", "trickle", "raw"
OVERSIZE_BYTES = 2 * 2**20  # of an OVERSIZE answer's message content


@dataclass(frozen=True)
class Behaviour:
    """What the stub does with one request: ``kind`` (module constants), the reply text, a delay (s)."""

    kind: str = REPLY
    content: str = ""
    delay: float = 0.0
    status: int = 200
    retry_after: str | None = None


def completion_body(content: str, model: str = "stub") -> bytes:
    """A chat-completions response whose first choice's message is ``content``."""
    return json.dumps({"id": "stub", "object": "chat.completion", "model": model,
                       "choices": [{"index": 0, "finish_reason": "stop",
                                    "message": {"role": "assistant", "content": content}}]}).encode()


class StubChatServer:
    """A loopback chat-completions server playing ``script``; use as a context manager."""

    def __init__(self, script: Sequence[Behaviour] = (Behaviour(),), port: int = 0):
        """``port`` 0: a free one (see :attr:`base_url`)."""
        self.script = list(script) or [Behaviour()]
        self.received: list[dict[str, Any]] = []  # each request's headers and JSON body (tests read them)
        self._lock = threading.Lock()
        self._served = 0
        stub = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args: Any) -> None:  # quiet
                return

            def do_POST(self) -> None:  # noqa: N802 - http.server's name
                stub._handle(self)

            def do_GET(self) -> None:  # noqa: N802 - http.server's name
                stub._handle(self)

        self._server = ThreadingHTTPServer(("127.0.0.1", int(port)), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="stub-chat-server", daemon=True)

    @property
    def base_url(self) -> str:
        host, port = self._server.server_address[:2]
        return f"http://{host}:{port}/v1"

    def start(self) -> "StubChatServer":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()

    def __enter__(self) -> "StubChatServer":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def _next(self) -> Behaviour:
        with self._lock:
            behaviour = self.script[min(self._served, len(self.script) - 1)]
            self._served += 1
            return behaviour

    def _handle(self, handler: BaseHTTPRequestHandler) -> None:
        length = int(handler.headers.get("Content-Length") or 0)
        raw = handler.rfile.read(min(length, 4 * 2**20))
        try:
            body = json.loads(raw)
        except ValueError:
            body = None
        with self._lock:
            self.received.append({"method": handler.command, "path": handler.path,
                                  "headers": dict(handler.headers.items()), "body": body})
        behaviour = self._next()
        if behaviour.delay and behaviour.kind != TRICKLE:
            time.sleep(behaviour.delay)
        try:
            if behaviour.kind == DROP:
                handler.connection.shutdown(socket.SHUT_RDWR)
                handler.close_connection = True
                return
            if behaviour.kind == NO_STRUCTURED and isinstance(body, dict) and "response_format" in body:
                self._send(handler, 400, b'{"error": "response_format is not supported"}')
                return
            if behaviour.kind == STATUS:
                extra = {"Retry-After": behaviour.retry_after} if behaviour.retry_after is not None else {}
                body = json.dumps({"error": behaviour.content or "stub error"}).encode()
                self._send(handler, behaviour.status, body, extra)
                return
            if behaviour.kind == REDIRECT:
                status = behaviour.status if 300 <= behaviour.status < 400 else 302
                self._send(handler, status, b"", {"Location": behaviour.content})
                return
            if behaviour.kind == ECHO_KEY:
                token = str(handler.headers.get("Authorization") or "").removeprefix("Bearer ")
                text = behaviour.content.replace("{key}", token)
                if behaviour.status != 200:
                    self._send(handler, behaviour.status, json.dumps({"error": text}).encode())
                else:
                    self._send(handler, 200, completion_body(text))
                return
            if behaviour.kind == TRICKLE:
                self._trickle(handler, completion_body(behaviour.content), behaviour.delay or 1.0)
                return
            if behaviour.kind == RAW:
                self._send(handler, 200, behaviour.content.encode())
                return
            if behaviour.kind == OVERSIZE:
                self._send(handler, 200, completion_body("{" + " " * OVERSIZE_BYTES + "}"))
                return
            self._send(handler, 200, completion_body(behaviour.content))
        except OSError:  # the client gave up (its timeout) or went away mid-answer (TLS too): fine
            handler.close_connection = True

    @staticmethod
    def _trickle(handler: BaseHTTPRequestHandler, payload: bytes, interval: float) -> None:
        """The whole answer (status line, headers, body), one byte every ``interval`` seconds."""
        head = (f"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {len(payload)}\r\n"
                "Connection: close\r\n\r\n").encode()
        handler.close_connection = True
        for i in range(len(head) + len(payload)):
            byte = head[i:i + 1] if i < len(head) else payload[i - len(head):i - len(head) + 1]
            handler.wfile.write(byte)
            handler.wfile.flush()
            time.sleep(interval)

    @staticmethod
    def _send(handler: BaseHTTPRequestHandler, status: int, payload: bytes, headers: dict | None = None) -> None:
        handler.send_response(status)
        handler.send_header("Content-Type", "application/json")
        handler.send_header("Content-Length", str(len(payload)))
        for name, value in (headers or {}).items():
            handler.send_header(name, value)
        handler.end_headers()
        handler.wfile.write(payload)


def closed_port_url() -> str:
    """The URL of a loopback port nothing listens on (a server that is down)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    return f"http://127.0.0.1:{port}/v1"


def serve(argv: Sequence[str] | None = None) -> None:
    """``python -m svmpc.tasks.stub_chat_server --reply TEXT [--port 8089] [--delay S]``: a dry run's server.

    Answers every request with ``--reply`` until interrupted, so a ``--planner-url`` command can be
    tried end to end without a model (the URL to give is printed)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m svmpc.tasks.stub_chat_server", description=serve.__doc__)
    parser.add_argument("--reply", required=True, help="the message content of every answer (e.g. a task JSON)")
    parser.add_argument("--port", type=int, default=8089, help="loopback port (0: any free one)")
    parser.add_argument("--delay", type=float, default=0.0, help="seconds before each answer")
    args = parser.parse_args(argv)
    stub = StubChatServer([Behaviour(content=args.reply, delay=max(0.0, args.delay))], port=args.port)
    print(f"stub model server at {stub.base_url} (Ctrl-C stops it)", flush=True)
    try:
        stub._server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        stub._server.server_close()


if __name__ == "__main__":
    serve()
