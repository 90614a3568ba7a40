"""The lock files' pins against the advisories PyPI publishes, where pip-audit cannot ask.

pip-audit asks PyPI for each pinned release (``/pypi/<name>/<version>/json``) or OSV. Where neither answers
(this project's build machines reach a PyPI mirror that serves only the per-project document), this reads
``/pypi/<name>/json`` instead. That document lists the advisories that affect the project's latest release.
So a pin that is the latest release is audited, and an older pin is reported as not covered, never as clean.

    python scripts/audit_latest.py requirements.lock requirements-train.lock --json out/audit.json

Exit status: 0 when no pinned release has a known advisory, 1 when one has, 2 for unusable arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
import urllib.error
import urllib.request
from pathlib import Path

INDEX = "https://pypi.org/pypi"


def pins(lock: Path) -> list[tuple[str, str]]:
    out = []
    for line in lock.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            out.append((name.strip(), version.split(";")[0].strip()))
    return out


def check(name: str, version: str, timeout_s: float, index: str = INDEX) -> dict:
    try:
        with urllib.request.urlopen(f"{index}/{name}/json", timeout=timeout_s) as response:
            doc = json.load(response)
    except urllib.error.HTTPError as err:
        result = "not found" if err.code == 404 else "unreachable"
        return {"package": name, "pinned": version, "result": result, "detail": str(err)}
    except (urllib.error.URLError, TimeoutError, ValueError) as err:
        return {"package": name, "pinned": version, "result": "unreachable", "detail": str(err)}
    latest = doc.get("info", {}).get("version")
    advisories = [
        {"id": v.get("id"), "aliases": v.get("aliases", []), "fixed_in": v.get("fixed_in", [])}
        for v in doc.get("vulnerabilities") or []
    ]
    if version != latest:
        return {"package": name, "pinned": version, "latest": latest, "result": "not covered"}
    return {
        "package": name,
        "pinned": version,
        "latest": latest,
        "result": "advisories" if advisories else "no known advisory",
        "advisories": advisories,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("locks", nargs="+", type=Path)
    parser.add_argument("--json", type=Path, default=Path("out/audit.json"))
    parser.add_argument("--timeout", type=float, default=20.0)
    parser.add_argument("--index", default=INDEX, help="PyPI's JSON API (or a mirror of it)")
    args = parser.parse_args(argv)
    missing = [str(p) for p in args.locks if not p.is_file()]
    if missing:
        print(f"audit_latest: no such lock file: {', '.join(missing)}", file=sys.stderr)
        return 2
    seen = {}
    for lock in args.locks:
        for name, version in pins(lock):
            seen.setdefault(name.lower(), (name, version))
    results = [check(name, version, args.timeout, args.index) for name, version in sorted(seen.values())]
    for r in results:
        extra = ""
        if r["result"] == "not covered":
            extra = f" (PyPI's document covers {r['latest']} only)"
        elif r["result"] == "advisories":
            extra = ": " + ", ".join(f"{a['id']} fixed in {a['fixed_in'] or 'none'}" for a in r["advisories"])
        print(f"{r['package']}=={r['pinned']}: {r['result']}{extra}")
    counts: dict[str, int] = {}
    for r in results:
        counts[r["result"]] = counts.get(r["result"], 0) + 1
    print("; ".join(f"{n} {what}" for what, n in sorted(counts.items())))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"counts": counts, "packages": results}, indent=2) + "\n")
    return 1 if counts.get("advisories") else 0


if __name__ == "__main__":
    sys.exit(main())
