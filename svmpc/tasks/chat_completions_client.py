"""A language-model client over the OpenAI-compatible chat-completions HTTP API.

llama.cpp's ``llama-server``, vLLM, Ollama and hosted services all serve
``POST {base_url}/chat/completions``.  :class:`ChatCompletionsClient` is a
``client(prompt) -> str`` for :class:`~svmpc.tasks.LanguageModelPlanner`,
built on the standard library (``urllib``): no vendor SDK, no dependency.

- The API key is read from an environment variable (``OPENAI_API_KEY`` by
  default; none is needed by most local servers).  It is sent only in the
  ``Authorization`` header, never shown by ``repr``, and replaced by ``***``
  in every error message (a server may echo it back).
- Every socket operation has a timeout; 429 and 5xx answers and dropped
  connections are retried a bounded number of times with exponential backoff
  (``Retry-After`` is honoured up to a cap).
- A reply is read up to :data:`~svmpc.config.limits.MAX_PLANNER_REPLY_BYTES`
  and refused beyond.
- The task's JSON Schema is sent as ``response_format`` (structured output).
  A server that refuses the field (HTTP 400/404/422 with it, accepted
  without) is asked again without it, and from then on the strict text
  parser alone decides (JSON, optionally in one code fence; prose is refused).

Errors are :class:`ChatCompletionsError`; the planner turns them into a
rejected task.  The reply text itself is untrusted and parsed by the planner.
"""

from __future__ import annotations

import http.client
import json
import math
import os
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from svmpc.config.limits import MAX_PLANNER_REPLY_BYTES, MAX_PLANNER_TIMEOUT
from svmpc.errors import ConfigError

DEFAULT_API_KEY_ENV = "OPENAI_API_KEY"
DEFAULT_TIMEOUT = 30.0  # s, per socket operation
DEFAULT_RETRIES = 2
DEFAULT_BACKOFF = 0.5  # s, doubled at every retry
MAX_BACKOFF = 5.0  # s, also the cap on a server's Retry-After
RETRIED_STATUS = frozenset({429, 500, 502, 503, 504})
NO_STRUCTURED_STATUS = frozenset({400, 404, 422})  # how servers refuse an unknown response_format
MAX_MODEL_CHARS = 200
SYSTEM_MESSAGE = "You reply with exactly one JSON object and nothing else."


class ChatCompletionsError(Exception):
    """A request that produced no reply text (HTTP error, timeout, dropped connection, bad envelope)."""


def check_planner_url(url: str, option: str = "--planner-url") -> str:
    """An ``http://`` or ``https://`` URL with a host (one ConfigError line otherwise)."""
    parsed = urllib.parse.urlsplit(str(url))
    if parsed.scheme not in ("http", "https") or not parsed.hostname:
        raise ConfigError(f"{option} must be an http:// or https:// URL with a host, got {str(url)!r:.100}")
    return str(url)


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


def read_api_key(env_name: str | None, environ: Mapping[str, str] | None = None) -> str | None:
    """The key in ``env_name`` (default OPENAI_API_KEY, optional); a variable named explicitly must be set."""
    environ = os.environ if environ is None else environ
    if env_name is None:
        return environ.get(DEFAULT_API_KEY_ENV) or None
    if not env_name or not all(c.isalnum() or c == "_" for c in env_name):
        raise ConfigError(f"--api-key-env must be an environment variable name, got {env_name!r:.60}")
    key = environ.get(env_name)
    if not key:
        raise ConfigError(f"--api-key-env: environment variable {env_name} is not set (or empty)")
    return key


def chat_completions_url(base_url: str) -> str:
    """``{base_url}/chat/completions`` (a URL that already ends so is kept)."""
    base = check_planner_url(base_url).rstrip("/")
    return base if base.endswith("/chat/completions") else base + "/chat/completions"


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
                 sleep: Callable[[float], None] = time.sleep):
        """``schema``: the JSON Schema sent as ``response_format`` (None: plain text replies only)."""
        self.url = chat_completions_url(base_url)
        self.model = check_model_name(model)
        self.timeout = check_planner_timeout(timeout, "planner timeout")
        if isinstance(retries, bool) or not isinstance(retries, int) or not 0 <= retries <= 10:
            raise ConfigError(f"planner retries must be an integer in [0, 10], got {retries!r}")
        if not (math.isfinite(backoff) and 0.0 <= backoff <= max_backoff and math.isfinite(max_backoff)):
            raise ConfigError(f"planner backoff must be in [0, {max_backoff:g}] s, got {backoff!r}")
        self.retries, self.backoff, self.max_backoff = retries, float(backoff), float(max_backoff)
        self.max_reply_bytes = int(max_reply_bytes)
        self._api_key = api_key or None
        self.schema = None if schema is None else dict(schema)
        self.structured = self.schema is not None  # False once the server refused response_format
        self._sleep = sleep
        self.last = Exchange()

    @property
    def has_api_key(self) -> bool:
        """Whether a key is sent (the key itself is never exposed)."""
        return self._api_key is not None

    def __repr__(self) -> str:  # never the key
        return (f"ChatCompletionsClient(url={self.url!r}, model={self.model!r}, "
                f"api_key={'***' if self._api_key else None}, timeout={self.timeout:g})")

    # -- the call ---------------------------------------------------------------------------
    def __call__(self, prompt: str) -> str:
        """The model's reply to ``prompt`` (ChatCompletionsError when there is none)."""
        self.last = Exchange()
        try:
            return self._complete(prompt)
        except ChatCompletionsError as exc:
            raise ChatCompletionsError(self.redact(str(exc))) from None

    def redact(self, text: str) -> str:
        """``text`` with the API key replaced by ``***``."""
        return text.replace(self._api_key, "***") if self._api_key else text

    def _complete(self, prompt: str) -> str:
        for attempt in range(self.retries + 1):
            structured = self.structured
            self.last.structured = structured
            try:
                return self._post(prompt, structured)
            except _Retry as retry:
                if attempt == self.retries:
                    raise ChatCompletionsError(f"{retry.reason} (after {attempt + 1} attempt(s))") from None
                wait = self.backoff * 2 ** attempt if retry.after is None else retry.after
                self._sleep(min(self.max_backoff, max(0.0, wait)))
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

    def _post(self, prompt: str, structured: bool) -> str:
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self._api_key:
            headers["Authorization"] = f"Bearer {self._api_key}"
        request = urllib.request.Request(self.url, data=self._body(prompt, structured), headers=headers,
                                         method="POST")
        self.last.attempts += 1
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as response:  # noqa: S310 - http(s) checked
                self.last.statuses.append(response.status)
                raw = self._read_bounded(response)
        except urllib.error.HTTPError as error:
            self.last.statuses.append(error.code)
            snippet = _snippet(error)
            error.close()
            if error.code in RETRIED_STATUS:
                raise _Retry(f"HTTP {error.code}{snippet}", _retry_after(error.headers, self.max_backoff)) from None
            if structured and error.code in NO_STRUCTURED_STATUS:
                raise _NoStructured(error.code) from None
            raise ChatCompletionsError(f"HTTP {error.code}{snippet}") from None
        except (socket.timeout, TimeoutError):
            raise ChatCompletionsError(f"no reply within {self.timeout:g} s") from None
        except (http.client.RemoteDisconnected, ConnectionResetError, http.client.IncompleteRead) as error:
            raise _Retry(f"connection dropped ({type(error).__name__})", None) from None
        except urllib.error.URLError as error:
            reason = error.reason
            if isinstance(reason, (socket.timeout, TimeoutError)):
                raise ChatCompletionsError(f"no reply within {self.timeout:g} s") from None
            if isinstance(reason, (ConnectionResetError, http.client.RemoteDisconnected)):
                raise _Retry(f"connection dropped ({type(reason).__name__})", None) from None
            raise ChatCompletionsError(f"cannot reach {self.url}: {reason}") from None
        except (OSError, http.client.HTTPException) as error:
            raise ChatCompletionsError(f"request failed: {type(error).__name__}: {error}") from None
        return _reply_text(raw)

    def _read_bounded(self, response: Any) -> bytes:
        length = response.headers.get("Content-Length")
        if length is not None and length.isdigit() and int(length) > self.max_reply_bytes:
            raise ChatCompletionsError(f"reply too large ({int(length)} bytes, at most {self.max_reply_bytes})")
        raw = response.read(self.max_reply_bytes + 1)
        if len(raw) > self.max_reply_bytes:
            raise ChatCompletionsError(f"reply too large (over {self.max_reply_bytes} bytes)")
        return raw


class _Retry(Exception):
    def __init__(self, reason: str, after: float | None):
        super().__init__(reason)
        self.reason, self.after = reason, after


class _NoStructured(Exception):
    def __init__(self, status: int):
        super().__init__(status)
        self.status = status


def _retry_after(headers: Any, cap: float) -> float | None:
    """The ``Retry-After`` seconds (capped), or None when absent or not a number of seconds."""
    value = headers.get("Retry-After") if headers is not None else None
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        return None
    return min(cap, seconds) if math.isfinite(seconds) and seconds >= 0.0 else None


def _snippet(error: urllib.error.HTTPError) -> str:
    try:
        text = error.read(200).decode("utf-8", "replace")
    except Exception:  # noqa: BLE001 - the body is only a hint
        return ""
    text = " ".join(text.split())[:120]
    return f": {text}" if text else ""


def _reply_text(raw: bytes) -> str:
    """``choices[0].message.content`` of a chat-completions response."""
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise ChatCompletionsError("the server's response is not JSON") from None
    try:
        content = data["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise ChatCompletionsError("the server's response has no choices[0].message.content") from None
    if not isinstance(content, str):
        raise ChatCompletionsError(f"choices[0].message.content is {type(content).__name__}, not text")
    return content
