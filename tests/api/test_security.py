"""Security: hashed keys compared in constant time, tenants isolated on every route and in storage,
no pickle on the wire (a pickled message to the real worker runs nothing), webhook URLs checked
against SSRF."""

from __future__ import annotations

import hashlib
import ipaddress
import socket
import threading
import time
import uuid

import pytest
from fastapi.testclient import TestClient

from api.webhook import CallbackURLError, address_refusal, check_callback_url
from tests.integration.stack import sample_files, wait_for
from tmt.settings import Settings, hash_key

# ---------------------------------------------------------------------------------------------- keys


def test_keys_are_stored_as_hashes_and_plain_keys_only_in_development(settings):
    from api.main import create_app

    hashed = settings.model_copy(update={"api_keys": {hash_key("s3cret-a"): "alpha", "kb": "beta"}})
    hashed = Settings(**{**settings.model_dump(), "api_keys": hashed.api_keys})
    digests = dict(hashed.key_digests())
    assert hashlib.sha256(b"s3cret-a").digest() in digests and hashlib.sha256(b"kb").digest() in digests
    assert all(len(d) == 32 for d in digests)  # only digests are compared, never the keys themselves
    with TestClient(create_app(hashed), raise_server_exceptions=False) as c:
        assert c.get("/transfer", headers={"Authorization": "Bearer s3cret-a"}).status_code == 200
        assert c.get("/transfer", headers={"Authorization": "Bearer kb"}).status_code == 200
        for bad in (hash_key("s3cret-a"), "s3cret-", "s3cret-a2", "KB"):  # the hash itself is not a key
            r = c.get("/transfer", headers={"Authorization": f"Bearer {bad}"})
            assert r.status_code == 401 and r.json()["error"]["code"] == "invalid_api_key", bad
    with pytest.raises(ValueError, match="plain key"):
        Settings(environment="production", api_keys={"plain": "acme"}, webhook_secret="x")
    with pytest.raises(ValueError, match="placeholder"):
        Settings(environment="production", api_keys={hash_key("dev-key"): "dev"}, webhook_secret="x")


def test_key_check_compares_every_key_without_early_exit():
    import inspect

    from api import deps

    source = inspect.getsource(deps.get_tenant)
    assert "compare_digest" in source and "sha256" in source
    loop = source[source.index("for known") :]
    assert "return" not in loop.split("\n    if found is None")[0]  # no return inside the loop


# ---------------------------------------------------------------------------------------------- tenants


def test_other_tenant_gets_404_on_every_job_route(client, settings):
    r = client.post("/transfer", files=sample_files())
    job_id = r.json()["id"]
    assert (settings.storage_dir / "alpha" / job_id / "input" / "shape.glb").is_file()
    assert not (settings.storage_dir / "beta").exists()
    spec = client.get("/openapi.json").json()["paths"]
    routes = [
        (m.upper(), path) for path, ops in spec.items() if path.startswith("/transfer/{job_id}") for m in ops
    ]
    assert len(routes) >= 6, routes  # status, events, result, report, previews, delete
    other = {"Authorization": "Bearer kb"}
    for method, path in routes:
        url = path.replace("{job_id}", job_id).replace("{name}", "result")
        r = client.request(method, url, headers=other)
        assert r.status_code == 404 and r.json()["error"]["code"] == "not_found", (method, path)
        mine = client.request(method, url) if method == "GET" and "events" not in path else None
        assert mine is None or mine.status_code in (200, 409), (method, path)
    assert client.get(f"/transfer/{job_id}").json()["status"] == "queued"  # B's DELETE did nothing
    assert client.get("/transfer", headers=other).json()["count"] == 0


def test_huge_pagination_is_a_4xx(client):
    # found by schemathesis (tmt bench api-fuzz): an offset past 64 bits was a 500 from Redis
    for query in ("offset=207440665562464124928", "offset=-1", "limit=0", "limit=101"):
        r = client.get(f"/transfer?{query}")
        assert r.status_code == 422 and r.json()["error"]["code"] == "invalid_request", query


# ---------------------------------------------------------------------------------------------- pickle


def test_celery_speaks_json_only(settings):
    from api.queue import celery_config, producer

    conf = celery_config(settings)
    assert conf["task_serializer"] == conf["result_serializer"] == "json"
    assert conf["accept_content"] == ["json"]
    app = producer(settings)
    assert app.conf.accept_content == ["json"] and app.conf.task_serializer == "json"


class _Canary:
    """Unpickling this creates a file: the proof that a pickled message was deserialised."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))


def test_pickled_message_is_refused_by_the_worker(stack, tmp_path):
    from kombu import Connection

    marker = tmp_path / "unpickled"
    pool_pid = stack.worker_child_pid()
    queue = stack.env.get("TMT_QUEUE", "transfer")
    task_id = uuid.uuid4().hex
    with Connection(stack.redis.url) as conn:
        conn.Producer(serializer="pickle").publish(
            ((_Canary(str(marker)),), {}, {}),
            routing_key=queue,
            exchange="",
            headers={"lang": "py", "task": "worker.transfer", "id": task_id, "root_id": task_id},
        )
    client = stack.redis.client
    wait_for(lambda: client.llen(queue) == 0, 20, "the worker takes the message off the queue")
    time.sleep(1.0)
    assert not marker.exists()
    assert stack.worker.poll() is None and stack.worker_child_pid() == pool_pid
    log = stack.worker_log.read_text(errors="replace")
    assert "ContentDisallowed" in log or "disallowed" in log.lower() or "refused" in log.lower(), log[-2000:]


# ---------------------------------------------------------------------------------------------- SSRF


@pytest.mark.parametrize(
    "url",
    [
        "http://127.0.0.1/x",
        "http://127.1/x",  # short form
        "http://2130706433/x",  # 127.0.0.1 as one number
        "http://0x7f.1/x",
        "http://0/x",  # 0.0.0.0
        "http://localhost:8080/x",  # a name resolving to loopback
        "http://[::1]/x",
        "http://[::ffff:127.0.0.1]/x",  # IPv4-mapped IPv6
        "http://[::ffff:10.0.0.1]/x",
        "http://[64:ff9b::a00:1]/x",  # NAT64 of 10.0.0.1
        "http://[2002:7f00:1::]/x",  # 6to4 of 127.0.0.1
        "http://[::127.0.0.1]/x",  # IPv4-compatible
        "http://10.1.2.3/",
        "http://172.16.0.1/",
        "http://192.168.1.1/",
        "http://100.64.0.1/",  # carrier-grade NAT
        "http://169.254.169.254/latest/meta-data/",  # cloud metadata
        "http://[fd00:ec2::254]/",  # AWS IPv6 metadata
        "http://[fe80::1]/",  # link-local
        "http://224.0.0.1/",  # multicast
        "http://user:pw@example.com/",
        "gopher://example.com/",
        "file:///etc/passwd",
        "http://example.com:99999/",  # no such port
        "http:///x",
    ],
)
def test_callback_urls_refused(url):
    with pytest.raises(CallbackURLError):
        check_callback_url(url)


def test_a_dns_name_resolving_to_a_private_address_is_refused(monkeypatch):
    answers = {
        "hooks.example.com": ["93.184.215.14"],
        "rebind.example.com": ["93.184.215.14", "10.0.0.7"],  # one private answer is enough to refuse
        "v6.example.com": ["::ffff:192.168.0.1"],
    }

    def fake_getaddrinfo(host, port, *args, **kwargs):
        if host not in answers:
            raise socket.gaierror(host)
        family = {4: socket.AF_INET, 6: socket.AF_INET6}
        return [
            (family[ipaddress.ip_address(a).version], socket.SOCK_STREAM, 6, "", (a, port))
            for a in answers[host]
        ]

    monkeypatch.setattr(socket, "getaddrinfo", fake_getaddrinfo)
    assert check_callback_url("https://hooks.example.com/tmt")
    for host in ("rebind.example.com", "v6.example.com", "nxdomain.example.com"):
        with pytest.raises(CallbackURLError):
            check_callback_url(f"https://{host}/tmt")


def test_allow_private_still_refuses_metadata_and_link_local():
    assert check_callback_url("http://127.0.0.1:8080/hook", allow_private=True)
    assert check_callback_url("http://10.0.0.2/hook", allow_private=True)
    for url in ("http://169.254.169.254/", "http://[fe80::1]/", "http://[::ffff:169.254.169.254]/"):
        with pytest.raises(CallbackURLError):
            check_callback_url(url, allow_private=True)
    assert address_refusal(ipaddress.ip_address("8.8.8.8")) is None
    assert address_refusal(ipaddress.ip_address("2606:4700::1111")) is None


def test_delivery_connects_to_the_address_the_check_approved(monkeypatch):
    """DNS rebinding: the name answers once with an approved address, then with another. The delivery
    goes to the approved one, naming the host in the Host header, and never asks DNS again."""
    from http.server import BaseHTTPRequestHandler, HTTPServer

    from api.webhook import deliver, resolve_callback

    seen: list[str] = []

    class Receiver(BaseHTTPRequestHandler):
        def do_POST(self):
            seen.append(self.headers["Host"])
            self.rfile.read(int(self.headers["Content-Length"]))
            self.send_response(204)
            self.end_headers()

        def log_message(self, *args):
            pass

    server = HTTPServer(("127.0.0.1", 0), Receiver)
    port = server.server_address[1]
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    lookups = []

    def rebinding_getaddrinfo(host, port_, *args, **kwargs):
        try:
            answer = str(ipaddress.ip_address(host))  # a literal: the connection's own lookup
        except ValueError:
            lookups.append(host)
            answer = "127.0.0.1" if len(lookups) == 1 else "10.9.9.9"  # a second answer would go elsewhere
        return [(socket.AF_INET, socket.SOCK_STREAM, 6, "", (answer, port_))]

    monkeypatch.setattr(socket, "getaddrinfo", rebinding_getaddrinfo)
    url = f"http://hooks.rebind.test:{port}/hook"
    try:
        address = resolve_callback(url, allow_private=True)
        assert str(address) == "127.0.0.1"
        assert deliver(url, {"id": "j"}, "secret", timeout_s=5, address=address) == 204
    finally:
        server.shutdown()
    assert seen == [f"hooks.rebind.test:{port}"] and lookups == ["hooks.rebind.test"]


def test_pinned_https_keeps_the_host_name_for_tls():
    from api.webhook import pinned_request

    pinned = ipaddress.ip_address("2606:4700::1")
    url, headers, extensions = pinned_request("https://hooks.example.com/tmt?a=1", pinned)
    assert url == "https://[2606:4700::1]/tmt?a=1"
    assert headers == {"Host": "hooks.example.com"} and extensions == {"sni_hostname": "hooks.example.com"}
