"""Certificates made with openssl in the test, and the shipped deploy/ configurations pointed
at them (so the tests run the very files users copy)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


def make_certs(etc: Path) -> Path:
    """A CA, a router certificate for localhost/127.0.0.1 and a client certificate, in etc/tls."""
    tls = etc / "tls"
    tls.mkdir(parents=True, exist_ok=True)
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=evofarm test CA",
             "-keyout", "ca.key", "-out", "ca.crt", cwd=tls)
    for name, cn, ext in (("router", "localhost", "subjectAltName=DNS:localhost,IP:127.0.0.1"),
                          ("client", "evofarm-worker", "extendedKeyUsage=clientAuth")):
        _openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={cn}", "-keyout", f"{name}.key",
                 "-out", f"{name}.csr", cwd=tls)
        (tls / f"{name}.ext").write_text(ext + "\n")
        _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.crt", "-CAkey", "ca.key", "-CAcreateserial",
                 "-days", "2", "-extfile", f"{name}.ext", "-out", f"{name}.crt", cwd=tls)
    shutil.copy(DEPLOY / "router" / "users.txt.example", etc / "users.txt")
    return tls


def deployed(tmp: Path, relative: str) -> Path:
    """A copy of deploy/<relative> whose paths point at the test's etc/ and router at localhost."""
    text = (DEPLOY / relative).read_text()
    text = text.replace("/etc/evofarm/", f"{tmp / 'etc'}/").replace("router.lab.example", "localhost")
    out = tmp / relative.replace("/", "-")
    out.write_text(text)
    return out


def openssl_available() -> bool:
    return shutil.which("openssl") is not None
