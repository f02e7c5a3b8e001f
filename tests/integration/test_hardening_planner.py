"""The planner client against hostile loopback servers: redirects, echoed keys, trickles, deep nesting.

Every server is a :class:`~svmpc.tasks.stub_chat_server.StubChatServer` on 127.0.0.1 (a second one on
another port stands for another host).  The client refuses every redirect, so the key reaches only the
configured host; the key is redacted from the reply text, every error and what the CLI prints and
writes; one deadline bounds the whole call; a reply nested too deeply is the client's one-line error.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from shipped_files import REPO_ROOT
from svmpc.errors import ConfigError
from svmpc.tasks import LanguageModelPlanner, TaskError
from svmpc.tasks.chat_completions_client import (
    ChatCompletionsClient,
    ChatCompletionsError,
    check_planner_url,
    json_nesting_exceeds,
    read_api_key,
)
from svmpc.tasks.stub_chat_server import ECHO_KEY, RAW, REDIRECT, STATUS, TRICKLE, Behaviour, StubChatServer

KEY = "kq7Zx-hardening-3e9f1b2a"
KUKA = str(REPO_ROOT / "svmpc" / "config" / "scenarios" / "kuka_paper.toml")
LANDMARKS = {"dock": (4.0, 0.0), "north_bay": (0.0, 4.0)}
GOOD = '{"goal": "dock"}'


def _client(url: str, **kw) -> ChatCompletionsClient:
    kw.setdefault("backoff", 0.01)
    kw.setdefault("timeout", 5.0)
    return ChatCompletionsClient(url, "stub-model", api_key=kw.pop("api_key", KEY), **kw)


def _error(client: ChatCompletionsClient) -> str:
    with pytest.raises(ChatCompletionsError) as caught:
        client("prompt")
    return str(caught.value)


# ---------------------------------------------------------------- redirects
@pytest.mark.parametrize("status", [301, 302, 303, 307, 308])
def test_a_redirect_to_another_host_is_refused_and_the_key_never_arrives_there(status):
    with StubChatServer([Behaviour(content=GOOD)]) as other, \
            StubChatServer([Behaviour(REDIRECT, content=other.base_url + "/chat/completions",
                                      status=status)]) as configured:
        message = _error(_client(configured.base_url))
    assert f"HTTP {status}: redirects are refused" in message and "give the URL that answers" in message
    assert other.received == []  # neither the request nor the key reached the other host:port
    assert [r["headers"]["Authorization"] for r in configured.received] == [f"Bearer {KEY}"]


def test_a_same_host_redirect_and_one_to_plain_http_are_refused_too():
    with StubChatServer([Behaviour(REDIRECT, content="/v2/chat/completions"),
                         Behaviour(REDIRECT, content="http://127.0.0.1:1/v1/chat/completions")]) as server:
        client = _client(server.base_url)
        first, second = _error(client), _error(client)
    assert "HTTP 302: redirects are refused (to /v2/chat/completions)" in first
    assert "redirects are refused (to http://127.0.0.1:1/" in second
    assert len(server.received) == 2 and client.last.statuses == [302]  # not retried, not followed


def test_a_redirect_location_quoting_the_key_is_redacted():
    with StubChatServer([Behaviour(REDIRECT, content=f"http://127.0.0.1:1/steal?k={KEY}")]) as server:
        message = _error(_client(server.base_url))
    assert KEY not in message and "k=***" in message


def test_the_planner_turns_a_redirect_into_a_counted_rejection():
    with StubChatServer([Behaviour(content=GOOD)]) as other, \
            StubChatServer([Behaviour(REDIRECT, content=other.base_url)]) as configured:
        with pytest.raises(TaskError, match="redirects are refused"):
            LanguageModelPlanner(_client(configured.base_url), LANDMARKS).plan("go to the dock")
    assert other.received == []


# ---------------------------------------------------------------- an echoed key
def test_a_reply_quoting_the_key_comes_back_redacted():
    with StubChatServer([Behaviour(ECHO_KEY, content='{"goal": "{key}", "label": "key {key}"}')]) as server:
        client = _client(server.base_url)
        reply = client("prompt")
        with pytest.raises(TaskError) as caught:
            LanguageModelPlanner(client, LANDMARKS).plan("go")
    assert KEY not in reply and json.loads(reply) == {"goal": "***", "label": "key ***"}
    assert KEY not in str(caught.value) and "unknown landmark '***'" in str(caught.value)


def test_an_error_body_quoting_the_key_is_redacted():
    with StubChatServer([Behaviour(ECHO_KEY, status=401, content="invalid key {key}")]) as server:
        message = _error(_client(server.base_url))
    assert "HTTP 401" in message and KEY not in message and "invalid key ***" in message


def test_a_key_cut_at_the_end_of_the_quoted_body_leaks_no_prefix():
    # 4096 bytes are read; whitespace collapses, so the start of a key cut at the window's end would show.
    pad = 4096 - len('{"error": "') - 10
    with StubChatServer([Behaviour(ECHO_KEY, status=403, content=" " * pad + "{key}")]) as server:
        message = _error(_client(server.base_url))
    assert "HTTP 403" in message and KEY[:6] not in message


def test_escaped_forms_of_the_key_are_redacted_too():
    key = 'ab"c\\d-0123456789'
    client = _client("http://127.0.0.1:1/v1", api_key=key)
    text = f"{key} {json.dumps(key)} {key!r}"
    assert client.redact(text).count("***") == 3 and "0123456789" not in client.redact(text)
    assert key not in repr(client)


def test_keys_and_urls_that_would_break_the_header_or_leak_are_config_errors():
    for bad in ("sk-1\r\nX-Evil: 1", "sk 1", "sk-\u00e9"):
        with pytest.raises(ConfigError, match="printable ASCII"):
            read_api_key("SVMPC_K", environ={"SVMPC_K": bad})
        with pytest.raises(ConfigError):
            ChatCompletionsClient("http://127.0.0.1:1/v1", "m", api_key=bad)
    with pytest.raises(ConfigError, match="user name or password"):
        check_planner_url(f"http://user:{KEY}@127.0.0.1:8080/v1")
    for url in ("http://127.0.0.1:99999/v1", "http://127.0.0.1:x/v1", "http://host/v 1", "http://host/\x00"):
        with pytest.raises(ConfigError):
            check_planner_url(url)


# ---------------------------------------------------------------- one deadline
def test_a_server_trickling_one_byte_a_second_is_cut_off_at_the_deadline():
    with StubChatServer([Behaviour(TRICKLE, content=GOOD, delay=1.0)]) as server:
        client = _client(server.base_url, timeout=2.0)
        start = time.monotonic()
        message = _error(client)
        elapsed = time.monotonic() - start
    assert "no reply within 2 s" in message
    assert 1.9 <= elapsed < 3.0 and client.last.attempts == 1


def test_retries_and_their_backoff_stay_within_the_deadline():
    with StubChatServer([Behaviour(STATUS, status=503, retry_after="5")]) as server:
        client = _client(server.base_url, timeout=1.0, max_backoff=5.0)
        start = time.monotonic()
        message = _error(client)
        elapsed = time.monotonic() - start
    assert "HTTP 503" in message and "no time left for another within 1 s" in message
    assert elapsed < 1.0 and client.last.attempts == 1


def test_a_slow_answer_then_retries_share_one_deadline():
    with StubChatServer([Behaviour(STATUS, status=500, delay=0.4)]) as server:
        client = _client(server.base_url, timeout=1.0, retries=10, backoff=0.0)
        start = time.monotonic()
        _error(client)
        elapsed = time.monotonic() - start
    assert elapsed < 1.5 and client.last.attempts <= 3  # not 11 attempts of 0.4 s each


# ---------------------------------------------------------------- nesting and sizes
def test_an_envelope_nested_200000_levels_deep_is_the_clients_error():
    with StubChatServer([Behaviour(RAW, content="[" * 200_000 + "]" * 200_000)]) as server:
        message = _error(_client(server.base_url, max_reply_bytes=1_000_000))
    assert "nested too deeply (more than 32 levels)" in message


def test_content_nested_deeply_is_a_task_error_not_a_recursion_error():
    content = '{"goal": ' + "[" * 29_000 + "]" * 29_000 + "}"
    with StubChatServer([Behaviour(content=content)]) as server:
        with pytest.raises(TaskError, match="nested too deeply"):
            LanguageModelPlanner(_client(server.base_url), LANDMARKS).plan("go")


def test_a_content_length_of_thousands_of_digits_is_too_large_not_a_value_error():
    class Huge(StubChatServer):
        @staticmethod
        def _send(handler, status, payload, headers=None):
            handler.send_response(status)
            handler.send_header("Content-Length", "9" * 5000)
            handler.end_headers()
            handler.wfile.write(payload)

    with Huge([Behaviour(content=GOOD)]) as server:
        assert "reply too large" in _error(_client(server.base_url))


@pytest.mark.parametrize("text, deep", [
    ("[" * 32 + "]" * 32, False),
    ("[" * 33 + "]" * 33, True),
    ('{"a": "' + "[" * 100 + '"}', False),  # brackets inside a string
    ('{"a": "\\"' + "{" * 100 + '"}', False),  # an escaped quote does not end the string
    ('{"a": "\\\\"' + ", " + "[" * 40, True),  # an escaped backslash does
    ('{"choices": [{"message": {"content": "x"}}]}', False),
])
def test_the_nesting_scan_ignores_brackets_inside_strings(text, deep):
    assert json_nesting_exceeds(text) is deep


# ---------------------------------------------------------------- through the command line
def test_cli_an_echoing_server_and_a_key_in_the_command_leave_no_key_anywhere(tmp_path, monkeypatch, svmpc_main):
    monkeypatch.setenv("SVMPC_TEST_KEY", KEY)
    script = [Behaviour(ECHO_KEY, content='{"goal": "{key}"}')]
    with StubChatServer(script) as server:
        code, out, err = svmpc_main(
            ["run", "--scenario", KUKA, "--command", f"go to {KEY}", "--planner-url", server.base_url, "--model", "stub",
             "--api-key-env", "SVMPC_TEST_KEY", "--value", "none", "--out", str(tmp_path / "out")], tmp_path)
    assert code == 2 and "refused: the planner gave no valid task" in err and len(err.strip().splitlines()) == 1
    assert "unknown place '***'" in err
    files = {path.name: path.read_bytes() for path in (tmp_path / "out").iterdir()}
    assert "task_rollout.json" in files
    for where, text in {"stdout": out.encode(), "stderr": err.encode(), **files}.items():
        assert KEY.encode() not in text, where
    result = json.loads(files["task_rollout.json"])
    assert result["command"] == "go to ***" and result["planner"]["api_key_set"] is True


def test_cli_a_redirect_is_refused_in_one_line_and_the_other_host_gets_nothing(tmp_path, monkeypatch, svmpc_main):
    monkeypatch.setenv("SVMPC_TEST_KEY", KEY)
    with StubChatServer([Behaviour(content='{"goal": "shelf"}')]) as other, \
            StubChatServer([Behaviour(REDIRECT, content=other.base_url + "/chat/completions")]) as configured:
        code, out, err = svmpc_main(
            ["run", "--scenario", KUKA, "--command", "go to the shelf", "--planner-url", configured.base_url, "--model", "stub",
             "--api-key-env", "SVMPC_TEST_KEY", "--value", "none", "--out", str(tmp_path / "out")], tmp_path)
    assert code == 2 and "HTTP 302: redirects are refused" in err and len(err.strip().splitlines()) == 1
    assert other.received == [] and KEY not in out + err
    assert Path(tmp_path / "out" / "task_rollout.json").exists()


# ---------------------------------------------------------------- over TLS
@pytest.fixture(scope="module")
def tls(tmp_path_factory):
    """(server context, client context) for a self-signed certificate of 127.0.0.1."""
    import datetime
    import ipaddress
    import ssl

    pytest.importorskip("cryptography")
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "127.0.0.1")])
    now = datetime.datetime.now(datetime.timezone.utc)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(1).not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                           critical=False)
            .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
            .sign(key, hashes.SHA256()))
    folder = tmp_path_factory.mktemp("tls")
    (folder / "cert.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    (folder / "key.pem").write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                                       serialization.PrivateFormat.PKCS8,
                                                       serialization.NoEncryption()))
    server = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    server.load_cert_chain(folder / "cert.pem", folder / "key.pem")
    return server, ssl.create_default_context(cafile=str(folder / "cert.pem"))


def _https(script, server_context) -> StubChatServer:
    stub = StubChatServer(script)
    stub._server.socket = server_context.wrap_socket(stub._server.socket, server_side=True)
    return stub


def test_https_works_and_a_redirect_from_https_to_http_is_refused(tls):
    server_context, client_context = tls
    with StubChatServer([Behaviour(content=GOOD)]) as plain, \
            _https([Behaviour(content=GOOD), Behaviour(REDIRECT, content=plain.base_url)], server_context) as secure:
        client = _client(secure.base_url.replace("http://", "https://"), tls_context=client_context)
        assert client("prompt") == GOOD
        message = _error(client)
    assert "HTTP 302: redirects are refused (to http://127.0.0.1:" in message
    assert plain.received == [] and secure.received[0]["headers"]["Authorization"] == f"Bearer {KEY}"


def test_https_unverified_is_refused_and_a_trickle_is_cut_off(tls):
    server_context, client_context = tls
    with _https([Behaviour(TRICKLE, content=GOOD, delay=1.0)], server_context) as secure:
        url = secure.base_url.replace("http://", "https://")
        assert "CERTIFICATE_VERIFY_FAILED" in _error(_client(url))  # the system's CAs do not know it
        client = _client(url, tls_context=client_context, timeout=1.5)
        start = time.monotonic()
        message = _error(client)
    assert "no reply within 1.5 s" in message and time.monotonic() - start < 2.5
