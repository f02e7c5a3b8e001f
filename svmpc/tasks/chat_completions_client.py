"""A language-model client over the OpenAI-compatible chat-completions HTTP API.

llama.cpp's ``llama-server``, vLLM, Ollama and hosted services all serve
``POST {base_url}/chat/completions``.  :class:`ChatCompletionsClient` is a
``client(prompt) -> str`` for :class:`~svmpc.tasks.LanguageModelPlanner`,
built on the standard library (``http.client``): no vendor SDK, no dependency.

- The API key is read from an environment variable (``OPENAI_API_KEY`` by
  default; none is needed by most local servers).  It is sent only in the
  ``Authorization`` header, to the host of the configured URL, and never
  shown by ``repr``.  The client is the one place where server text enters
  svmpc, so it redacts there: the reply it returns and every error message
  have the key (and its JSON- and repr-escaped forms) replaced by ``***``.
  A server may echo the key; nothing downstream sees it.
- **Redirects are refused** (any 3xx answer is a one-line error naming the
  status): a chat-completions POST has no reason to move, following one
  would send the request -- and with it the key, or the prompt to a host
  that was never configured -- elsewhere, and a ``302`` turns a POST into a
  GET that no completions endpoint answers.  Give the URL that answers.
- Environment proxy variables are not read (the key goes to the configured
  host only, never to a proxy in clear text).
- **One deadline for the whole call**: ``timeout`` seconds from the call to
  the reply text, across the connection, the TLS handshake, the request,
  every read of the answer, the retries and their backoff; each socket
  operation gets the time that is left, so a server trickling one byte a
  second is cut off at the deadline.  (Name resolution is the system's.)
- 429 and 5xx answers and dropped connections are retried a bounded number
  of times with exponential backoff (``Retry-After`` is honoured up to a
  cap) while time is left.
- A reply is read up to :data:`~svmpc.config.limits.MAX_PLANNER_REPLY_BYTES`
  and refused beyond; its nesting is checked against
  :data:`~svmpc.config.limits.MAX_NESTING_DEPTH` before it is parsed.
- The task's JSON Schema is sent as ``response_format`` (structured output).
  A server that refuses the field (HTTP 400/404/422 with it, accepted
  without) is asked again without it, and from then on the strict text
  parser alone decides (JSON, optionally in one code fence; prose is refused).

Errors are :class:`ChatCompletionsError`; the planner turns them into a
rejected task.  The reply text itself is untrusted and parsed by the planner.
"""

from __future__ import annotations

import functools
import http.client
import io
import json
import math
import os
import re
import socket
import ssl
import time
import urllib.parse
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from svmpc.config.limits import MAX_NESTING_DEPTH, MAX_PLANNER_REPLY_BYTES, MAX_PLANNER_TIMEOUT
from svmpc.errors import ConfigError

DEFAULT_API_KEY_ENV = "OPENAI_API_KEY"
DEFAULT_TIMEOUT = 30.0  # s, the whole call
DEFAULT_RETRIES = 2
DEFAULT_BACKOFF = 0.5  # s, doubled at every retry
MAX_BACKOFF = 5.0  # s, also the cap on a server's Retry-After
RETRIED_STATUS = frozenset({429, 500, 502, 503, 504})
NO_STRUCTURED_STATUS = frozenset({400, 404, 422})  # how servers refuse an unknown response_format
MAX_MODEL_CHARS = 200
SYSTEM_MESSAGE = "You reply with exactly one JSON object and nothing else."
REDACTED = "***"
ERROR_BODY_BYTES = 4096  # of an error answer, read to quote its start (redacted) in the error
ERROR_HINT_CHARS = 120  # of server text quoted in an error message
MAX_ERROR_CHARS = 300  # of one error message


class ChatCompletionsError(Exception):
    """A request that produced no reply text (HTTP error, timeout, dropped connection, bad envelope)."""


def check_planner_url(url: str, option: str = "--planner-url") -> str:
    """An ``http://`` or ``https://`` URL with a host and no credentials (one ConfigError line otherwise)."""
    text = str(url)
    if not text.isprintable() or any(c.isspace() for c in text):
        raise ConfigError(f"{option} must be a URL without spaces or control characters, got {text!r:.100}")
    try:
        parsed = urllib.parse.urlsplit(text)
        parsed.port  # noqa: B018 - raises ValueError on a port that is not a number in range
    except ValueError:
        raise ConfigError(f"{option} must be an http:// or https:// URL with a host, got {text!r:.100}") from None
    if parsed.scheme not in ("http", "https") or not parsed.hostname:
        raise ConfigError(f"{option} must be an http:// or https:// URL with a host, got {text!r:.100}")
    if parsed.username is not None or parsed.password is not None:
        raise ConfigError(f"{option} must not hold a user name or password; pass the key in an environment "
                          "variable (--api-key-env)")
    return text


def check_planner_timeout(timeout: float, option: str = "--planner-timeout") -> float:
    """A finite timeout in (0, MAX_PLANNER_TIMEOUT] seconds."""
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not (
            math.isfinite(timeout) and 0.0 < timeout <= MAX_PLANNER_TIMEOUT):
        raise ConfigError(f"{option} must be in (0, {MAX_PLANNER_TIMEOUT:g}] s, got {timeout!r}")
    return float(timeout)


def check_model_name(model: str, option: str = "--model") -> str:
    """A non-empty model name without control characters."""
    if not isinstance(model, str) or not model.strip() or len(model) > MAX_MODEL_CHARS or not model.isprintable():
        raise ConfigError(f"{option} must be a model name of 1-{MAX_MODEL_CHARS} printable characters, "
                          f"got {str(model)!r:.60}")
    return model


def check_api_key(key: str, where: str = "the API key") -> str:
    """A key that fits in an HTTP header: printable, no spaces (never quoted in the error)."""
    if not isinstance(key, str) or not key.isprintable() or any(c.isspace() for c in key) or \
            not key.isascii():
        raise ConfigError(f"{where} must be printable ASCII without spaces or control characters")
    return key


def read_api_key(env_name: str | None, environ: Mapping[str, str] | None = None) -> str | None:
    """The key in ``env_name`` (default OPENAI_API_KEY, optional); a variable named explicitly must be set."""
    environ = os.environ if environ is None else environ
    if env_name is None:
        key = environ.get(DEFAULT_API_KEY_ENV) or None
        return None if key is None else check_api_key(key, f"the API key in {DEFAULT_API_KEY_ENV}")
    if not env_name or not all(c.isalnum() or c == "_" for c in env_name):
        raise ConfigError(f"--api-key-env must be an environment variable name, got {env_name!r:.60}")
    key = environ.get(env_name)
    if not key:
        raise ConfigError(f"--api-key-env: environment variable {env_name} is not set (or empty)")
    return check_api_key(key, f"the API key in {env_name}")


def chat_completions_url(base_url: str) -> str:
    """``{base_url}/chat/completions`` (a URL that already ends so is kept)."""
    base = check_planner_url(base_url).rstrip("/")
    return base if base.endswith("/chat/completions") else base + "/chat/completions"


def json_nesting_exceeds(text: str, max_depth: int = MAX_NESTING_DEPTH) -> bool:
    """Whether the arrays and objects of JSON ``text`` nest deeper than ``max_depth`` (brackets inside
    strings ignored; one pass without recursion, stopping at the first level too deep)."""
    depth = 0
    for match in _BRACKET.finditer(_JSON_STRING.sub("", text)):
        if match.group() in "[{":
            depth += 1
            if depth > max_depth:
                return True
        else:
            depth -= 1
    return False


_JSON_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_BRACKET = re.compile(r"[\[\]{}]")


@dataclass
class Exchange:
    """What the last call did: attempts, HTTP statuses, whether structured output was used."""

    attempts: int = 0
    statuses: list = field(default_factory=list)
    structured: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"attempts": self.attempts, "http_statuses": list(self.statuses), "structured": self.structured}


class ChatCompletionsClient:
    """``client(prompt) -> reply text`` over ``POST {base_url}/chat/completions``."""

    def __init__(self, base_url: str, model: str, api_key: str | None = None, timeout: float = DEFAULT_TIMEOUT,
                 retries: int = DEFAULT_RETRIES, backoff: float = DEFAULT_BACKOFF, max_backoff: float = MAX_BACKOFF,
                 max_reply_bytes: int = MAX_PLANNER_REPLY_BYTES, schema: Mapping[str, Any] | None = None,
                 sleep: Callable[[float], None] = time.sleep, tls_context: ssl.SSLContext | None = None):
        """``timeout``: seconds for a whole call (retries included); ``schema``: the JSON Schema sent as
        ``response_format`` (None: plain text replies only); ``tls_context``: how an https server is
        verified (default: the system's certificate authorities, host names checked)."""
        self.url = chat_completions_url(base_url)
        parsed = urllib.parse.urlsplit(self.url)
        self._https = parsed.scheme == "https"
        self._host = parsed.hostname
        self._port = parsed.port or (443 if self._https else 80)
        self._path = (parsed.path or "/") + (f"?{parsed.query}" if parsed.query else "")
        self._tls = tls_context
        self.model = check_model_name(model)
        self.timeout = check_planner_timeout(timeout, "planner timeout")
        if isinstance(retries, bool) or not isinstance(retries, int) or not 0 <= retries <= 10:
            raise ConfigError(f"planner retries must be an integer in [0, 10], got {retries!r}")
        if not (math.isfinite(backoff) and 0.0 <= backoff <= max_backoff and math.isfinite(max_backoff)):
            raise ConfigError(f"planner backoff must be in [0, {max_backoff:g}] s, got {backoff!r}")
        self.retries, self.backoff, self.max_backoff = retries, float(backoff), float(max_backoff)
        self.max_reply_bytes = int(max_reply_bytes)
        self._api_key = check_api_key(api_key) if api_key else None
        self._key_forms = _key_forms(self._api_key)
        self.schema = None if schema is None else dict(schema)
        self.structured = self.schema is not None  # False once the server refused response_format
        self._sleep = sleep
        self.last = Exchange()

    @property
    def has_api_key(self) -> bool:
        """Whether a key is sent (the key itself is never exposed)."""
        return self._api_key is not None

    def __repr__(self) -> str:  # never the key
        return (f"ChatCompletionsClient(url={self.redact(self.url)!r}, model={self.model!r}, "
                f"api_key={REDACTED if self._api_key else None}, timeout={self.timeout:g})")

    # -- the call ---------------------------------------------------------------------------
    def __call__(self, prompt: str) -> str:
        """The model's reply to ``prompt``, the key redacted (ChatCompletionsError when there is none)."""
        self.last = Exchange()
        deadline = time.monotonic() + self.timeout
        try:
            return self.redact(self._complete(prompt, deadline))
        except ChatCompletionsError as exc:
            message = " ".join(self.redact(str(exc)).split())
            raise ChatCompletionsError(message[:MAX_ERROR_CHARS]) from None

    def redact(self, text: str) -> str:
        """``text`` with the API key (as sent, JSON- or repr-escaped) replaced by ``***``."""
        for form in self._key_forms:
            text = text.replace(form, REDACTED)
        return text

    def _complete(self, prompt: str, deadline: float) -> str:
        for attempt in range(self.retries + 1):
            structured = self.structured
            self.last.structured = structured
            try:
                return self._post(prompt, structured, deadline)
            except _Retry as retry:
                wait = self.backoff * 2 ** attempt if retry.after is None else retry.after
                wait = min(self.max_backoff, max(0.0, wait))
                if attempt == self.retries:
                    raise ChatCompletionsError(f"{retry.reason} (after {attempt + 1} attempt(s))") from None
                if time.monotonic() + wait >= deadline:
                    raise ChatCompletionsError(f"{retry.reason} (after {attempt + 1} attempt(s); no time left "
                                               f"for another within {self.timeout:g} s)") from None
                self._sleep(wait)
            except _NoStructured as refused:
                self.structured = False
                if attempt == self.retries:
                    raise ChatCompletionsError(f"HTTP {refused.status} with response_format") from None
        raise AssertionError("unreachable")  # pragma: no cover

    def _body(self, prompt: str, structured: bool) -> bytes:
        body: dict[str, Any] = {
            "model": self.model, "temperature": 0, "stream": False,
            "messages": [{"role": "system", "content": SYSTEM_MESSAGE}, {"role": "user", "content": prompt}],
        }
        if structured:
            body["response_format"] = {"type": "json_schema",
                                       "json_schema": {"name": "task_spec", "schema": self.schema}}
        return json.dumps(body).encode()

    def _connection(self, deadline: float) -> http.client.HTTPConnection:
        if self._https and self._tls is None:
            self._tls = ssl.create_default_context()
        return _DeadlineConnection(self._host, self._port, deadline, self._tls if self._https else None)

    def _post(self, prompt: str, structured: bool, deadline: float) -> str:
        headers = {"Content-Type": "application/json", "Accept": "application/json", "Connection": "close"}
        if self._api_key:
            headers["Authorization"] = f"Bearer {self._api_key}"
        body = self._body(prompt, structured)
        self.last.attempts += 1
        connection = None
        try:
            try:
                connection = self._connection(deadline)
                connection.connect()
            except (socket.timeout, TimeoutError):
                raise ChatCompletionsError(f"no reply within {self.timeout:g} s") from None
            except ConnectionResetError as error:
                raise _Retry(f"connection dropped ({type(error).__name__})", None) from None
            except OSError as error:
                raise ChatCompletionsError(f"cannot reach {self.url}: {_os_reason(error)}") from None
            connection.request("POST", self._path, body=body, headers=headers)
            response = connection.getresponse()
            self.last.statuses.append(response.status)
            self._check_status(response, structured)
            raw = self._read_bounded(response)
        except (ChatCompletionsError, _Retry, _NoStructured):
            raise
        except (socket.timeout, TimeoutError):
            raise ChatCompletionsError(f"no reply within {self.timeout:g} s") from None
        except (http.client.RemoteDisconnected, ConnectionResetError, BrokenPipeError,
                http.client.IncompleteRead) as error:
            raise _Retry(f"connection dropped ({type(error).__name__})", None) from None
        except (OSError, http.client.HTTPException, ValueError) as error:
            raise ChatCompletionsError(f"request failed: {type(error).__name__}: {error}") from None
        finally:
            if connection is not None:
                connection.close()
        return _reply_text(raw)

    def _check_status(self, response: http.client.HTTPResponse, structured: bool) -> None:
        status = response.status
        if 200 <= status < 300:
            return
        if 300 <= status < 400:
            where = self._hint(" ".join(str(response.getheader("Location") or "").split()), limit=100)
            raise ChatCompletionsError(f"HTTP {status}: redirects are refused (to {where or 'nowhere'}); "
                                       "give the URL that answers")
        snippet = self._error_snippet(response)
        if status in RETRIED_STATUS:
            raise _Retry(f"HTTP {status}{snippet}", _retry_after(response, self.max_backoff))
        if structured and status in NO_STRUCTURED_STATUS:
            raise _NoStructured(status)
        raise ChatCompletionsError(f"HTTP {status}{snippet}")

    def _hint(self, text: str, limit: int = ERROR_HINT_CHARS, cut: bool = False) -> str:
        """Server text fit for an error: one line, redacted before it is shortened.

        ``cut``: the text is the start of a longer body, so its end may hold the start of the key; the
        characters that could be are dropped."""
        text = self.redact(text)
        if cut and self._key_forms:
            text = text[:max(0, len(text) - len(self._key_forms[0]))]
        return " ".join(text.split())[:limit]

    def _error_snippet(self, response: http.client.HTTPResponse) -> str:
        try:
            payload = response.read(ERROR_BODY_BYTES)
        except Exception:  # noqa: BLE001 - the body is only a hint
            return ""
        text = self._hint(payload.decode("utf-8", "replace"), cut=len(payload) >= ERROR_BODY_BYTES)
        return f": {text}" if text else ""

    def _read_bounded(self, response: http.client.HTTPResponse) -> bytes:
        length = (response.getheader("Content-Length") or "").strip()
        if length.isascii() and length.isdigit() and (len(length) > 18 or int(length) > self.max_reply_bytes):
            raise ChatCompletionsError(f"reply too large ({length[:20]} bytes, at most {self.max_reply_bytes})")
        raw = response.read(self.max_reply_bytes + 1)
        if len(raw) > self.max_reply_bytes:
            raise ChatCompletionsError(f"reply too large (over {self.max_reply_bytes} bytes)")
        return raw


# ---------------------------------------------------------------- one deadline for every socket operation
def _remaining(deadline: float) -> float:
    """Seconds left before ``deadline`` (socket.timeout once there are none)."""
    left = deadline - time.monotonic()
    if left <= 0.0:
        raise socket.timeout("the deadline passed")
    return left


def _open_socket(host: str, port: int, deadline: float) -> socket.socket:
    """A TCP connection to the first address of ``host`` that answers, each try given the time left."""
    last: OSError | None = None
    for family, kind, proto, _, address in socket.getaddrinfo(host, port, type=socket.SOCK_STREAM):
        sock = socket.socket(family, kind, proto)
        try:
            sock.settimeout(_remaining(deadline))
            sock.connect(address)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            return sock
        except TimeoutError:
            sock.close()
            raise
        except OSError as error:
            sock.close()
            last = error
    raise last if last is not None else OSError(f"no address for {host}")


class _DeadlineReader(io.RawIOBase):
    """A socket's reads, each limited to the time left before the deadline."""

    def __init__(self, sock: socket.socket, raw: Any, deadline: float):
        self._sock, self._raw, self._deadline = sock, raw, deadline

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int | None:
        self._sock.settimeout(_remaining(self._deadline))
        return self._raw.readinto(buffer)

    def close(self) -> None:
        if not self.closed:
            self._raw.close()
        super().close()


class _DeadlineResponse(http.client.HTTPResponse):
    """An HTTP response whose status line, headers and body are all read by the deadline."""

    def __init__(self, sock: socket.socket, *args: Any, deadline: float, **kwargs: Any):
        super().__init__(sock, *args, **kwargs)
        self.fp = io.BufferedReader(_DeadlineReader(sock, self.fp.detach(), deadline))


class _DeadlineConnection(http.client.HTTPConnection):
    """One request to ``host:port`` (TLS with ``tls``), every step by ``deadline``; no proxy, no redirect."""

    def __init__(self, host: str, port: int, deadline: float, tls: ssl.SSLContext | None):
        super().__init__(host, port, timeout=_remaining(deadline))
        self.default_port = 443 if tls is not None else 80  # for the Host header
        self._deadline, self._tls_context = deadline, tls
        self.response_class = functools.partial(_DeadlineResponse, deadline=deadline)  # type: ignore[assignment]

    def connect(self) -> None:
        sock = _open_socket(self.host, self.port, self._deadline)
        try:
            if self._tls_context is not None:
                sock.settimeout(_remaining(self._deadline))  # the handshake as a whole
                sock = self._tls_context.wrap_socket(sock, server_hostname=self.host)
            sock.settimeout(_remaining(self._deadline))  # sending the request
        except BaseException:
            sock.close()
            raise
        self.sock = sock


# ---------------------------------------------------------------- helpers
class _Retry(Exception):
    def __init__(self, reason: str, after: float | None):
        super().__init__(reason)
        self.reason, self.after = reason, after


class _NoStructured(Exception):
    def __init__(self, status: int):
        super().__init__(status)
        self.status = status


def _key_forms(key: str | None) -> tuple[str, ...]:
    """The ways ``key`` may appear in text svmpc writes: as is, JSON-escaped, repr-escaped (longest first)."""
    if not key:
        return ()
    forms = {key, json.dumps(key)[1:-1], json.dumps(key, ensure_ascii=False)[1:-1], repr(key)[1:-1]}
    return tuple(sorted((form for form in forms if form), key=len, reverse=True))


def _os_reason(error: OSError) -> str:
    return str(error.strerror or error) if not isinstance(error, ssl.SSLError) else str(error)


def _retry_after(response: http.client.HTTPResponse, cap: float) -> float | None:
    """The ``Retry-After`` seconds (capped), or None when absent or not a number of seconds."""
    try:
        seconds = float(response.getheader("Retry-After"))  # None (absent): TypeError
    except (TypeError, ValueError):
        return None
    return min(cap, seconds) if math.isfinite(seconds) and seconds >= 0.0 else None


def _reply_text(raw: bytes) -> str:
    """``choices[0].message.content`` of a chat-completions response (nesting checked before parsing)."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ChatCompletionsError("the server's response is not JSON (not UTF-8)") from None
    too_deep = f"the server's response is nested too deeply (more than {MAX_NESTING_DEPTH} levels)"
    if json_nesting_exceeds(text):
        raise ChatCompletionsError(too_deep)
    try:
        data = json.loads(text)
    except RecursionError:  # pragma: no cover - the scan above refuses such text first
        raise ChatCompletionsError(too_deep) from None
    except ValueError:
        raise ChatCompletionsError("the server's response is not JSON") from None
    try:
        content = data["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise ChatCompletionsError("the server's response has no choices[0].message.content") from None
    if not isinstance(content, str):
        raise ChatCompletionsError(f"choices[0].message.content is {type(content).__name__}, not text")
    return content
