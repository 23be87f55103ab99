"""Certificate errors are named as such: Zenoh reports a TLS handshake it refused as a
connect timeout ("no Zenoh router answered"); a wrong CA, a certificate for another
address and an expired certificate each get an error that says which, against a real
TLS Zenoh router (``swarm router``)."""

from __future__ import annotations

import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.helpers import REPO_ROOT, SWARM
from transport.zenoh_transport import free_tcp_endpoint, tls_problem

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")]

ROOT = REPO_ROOT


def _ssl(tmp: Path, *args: str) -> None:
    subprocess.run(["openssl", *args], check=True, capture_output=True, cwd=tmp, timeout=60)


def _ca(tmp: Path, name: str) -> None:
    _ssl(tmp, "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{name}.key",
         "-out", f"{name}.crt", "-days", "2", "-subj", f"/CN=swarm test {name}")


def _server(tmp: Path, name: str, san: str, days: str) -> None:
    _ssl(tmp, "req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{name}.key", "-out",
         f"{name}.csr", "-subj", "/CN=swarm test server")
    (tmp / f"{name}.cnf").write_text(f"subjectAltName={san}\nbasicConstraints=CA:FALSE\n")
    _ssl(tmp, "x509", "-req", "-in", f"{name}.csr", "-CA", "ca.crt", "-CAkey", "ca.key",
         "-CAcreateserial", "-out", f"{name}.crt", "-days", days, "-extfile", f"{name}.cnf")


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("certs")
    _ca(tmp, "ca")
    _ca(tmp, "other")  # a CA that signed nothing of the router's
    _server(tmp, "good", "IP:127.0.0.1", "1")
    _server(tmp, "elsewhere", "IP:10.9.9.9", "1")  # a certificate for another address
    _server(tmp, "expired", "IP:127.0.0.1", "-1")  # ended a day before it began
    return tmp


@pytest.fixture
def router(certs: Path, request: pytest.FixtureRequest) -> Iterator[str]:
    ep = "tls/" + free_tcp_endpoint().split("/", 1)[1]
    name = request.param
    p = subprocess.Popen([*SWARM, "router", "--listen", ep, "--tls-cert",
                          str(certs / f"{name}.crt"), "--tls-key", str(certs / f"{name}.key")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    assert p.stderr is not None
    line = p.stderr.readline().decode()  # "swarm router listening on ..." as it starts
    assert "listening" in line, line
    port = int(ep.rsplit(":", 1)[1])
    end = time.monotonic() + 60
    while time.monotonic() < end:  # until its socket accepts (a deadline, not a sleep)
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            time.sleep(0.05)
    try:
        yield ep
    finally:
        p.terminate()
        p.communicate(timeout=30)


@pytest.mark.parametrize(("router", "ca", "why"), [
    ("good", "other", "unable to get local issuer certificate"),
    ("elsewhere", "ca", "IP address mismatch, certificate is not valid for '127.0.0.1'."),
    ("expired", "ca", "certificate has expired"),
], indirect=["router"])
def test_each_certificate_error_is_named(router: str, certs: Path, ca: str, why: str) -> None:
    assert tls_problem(router, str(certs / f"{ca}.crt")) == (
        f"TLS certificate error: {why} (the server's certificate, checked against --tls-ca "
        f"{certs / f'{ca}.crt'})")


@pytest.mark.parametrize("router", ["good"], indirect=True)
def test_a_good_certificate_is_no_problem_and_a_wrong_ca_fails_the_run_naming_it(
        router: str, certs: Path, tmp_path: Path) -> None:
    assert tls_problem(router, str(certs / "ca.crt")) is None
    p = subprocess.run([*SWARM, "run", "random_10", "--connect", router, "--tls-ca",
                        str(certs / "other.crt"), "--key-file", str(tmp_path / "k"),
                        "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       timeout=300, cwd=ROOT)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"cannot connect to {router}: TLS certificate error: unable to get local issuer " \
           f"certificate" in p.stderr, p.stderr
