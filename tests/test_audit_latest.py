"""``scripts/audit_latest.py`` against a local stand-in for PyPI's per-project JSON documents: a pin that is
the latest release is audited (its advisories reported, exit 1), an older pin is "not covered", never clean."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOCS = {
    "goodpkg": {"info": {"version": "2.0"}, "vulnerabilities": []},
    "badpkg": {"info": {"version": "1.1"}, "vulnerabilities": [{"id": "GHSA-test", "fixed_in": []}]},
    "oldpkg": {"info": {"version": "9.0"}, "vulnerabilities": []},
}


class _Index(BaseHTTPRequestHandler):
    def do_GET(self):
        name = self.path.strip("/").split("/")[0]
        doc = DOCS.get(name)
        self.send_response(200 if doc else 404)
        self.end_headers()
        if doc:
            self.wfile.write(json.dumps(doc).encode())

    def log_message(self, *args):
        pass


def _run(tmp_path: Path, lock_text: str) -> tuple[subprocess.CompletedProcess, dict]:
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Index)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        lock = tmp_path / "requirements.lock"
        lock.write_text(lock_text)
        out = tmp_path / "audit.json"
        index = f"http://127.0.0.1:{server.server_port}"
        argv = [sys.executable, str(REPO / "scripts" / "audit_latest.py"), str(lock), "--json", str(out)]
        done = subprocess.run([*argv, "--index", index], check=False, capture_output=True, text=True, timeout=60)
    finally:
        server.shutdown()
    return done, json.loads(out.read_text()) if out.exists() else {}


def test_latest_pins_are_audited_and_older_ones_not_covered(tmp_path):
    done, report = _run(tmp_path, "goodpkg==2.0\noldpkg==8.5  # a comment\n")
    assert done.returncode == 0, done.stdout + done.stderr
    results = {p["package"]: p["result"] for p in report["packages"]}
    assert results == {"goodpkg": "no known advisory", "oldpkg": "not covered"}
    assert "oldpkg==8.5: not covered (PyPI's document covers 9.0 only)" in done.stdout


def test_an_advisory_on_a_pinned_release_fails_the_audit(tmp_path):
    done, report = _run(tmp_path, "badpkg==1.1\ngoodpkg==2.0\n")
    assert done.returncode == 1
    assert "badpkg==1.1: advisories: GHSA-test" in done.stdout
    assert report["counts"] == {"advisories": 1, "no known advisory": 1}


def test_an_unknown_package_is_reported_not_found_not_clean(tmp_path):
    done, report = _run(tmp_path, "nosuchpkg==1.0\n")
    assert report["packages"][0]["result"] == "not found"
    assert "no known advisory" not in done.stdout


def test_a_missing_lock_file_is_exit_2(tmp_path):
    argv = [sys.executable, str(REPO / "scripts" / "audit_latest.py"), str(tmp_path / "nope.lock")]
    done = subprocess.run(argv, check=False, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "no such lock file" in done.stderr
