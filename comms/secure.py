"""Credentials for a secured run: a CA, one certificate per role, Zenoh configs with mTLS
and access control, so that agent i may publish only on its own keys and the world only
on the world's, and a process without a certificate of the run's CA cannot join.

``decoynet secure init DIR --run-id R --agents N`` writes::

    DIR/ca.pem                      the run's certificate authority (keep ca.key offline)
    DIR/<role>.pem, DIR/<role>.key  world, agent-0 … agent-(N-1), router, watcher
    DIR/<role>.json5                that role's Zenoh config (pass with --zenoh-config)

A role's certificate common name is the role; Zenoh matches it to the access-control
subjects. Every process applies the same rules to what it receives: a put or a token is
accepted from agent i only on ``agent/i/**``, ``alive/agent/i`` and ``ready/agent/i``;
from the world only on ``world/**`` and ``alive/world``; the world's session, the run's
router, forwards what it accepted (as the ``router`` role, the launcher's, may); the
watcher may only subscribe.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
from pathlib import Path
from typing import Any

from comms.errors import UsageError
from comms.keys import Keys

ROLES_FIXED = ("world", "router", "watcher")


def roles(n_agents: int) -> list[str]:
    """Every role of a run with ``n_agents`` agents."""
    return [*ROLES_FIXED, *(f"agent-{i}" for i in range(n_agents))]


def _write_private(path: Path, data: bytes) -> None:
    path.write_bytes(data)
    path.chmod(0o600)


def make_credentials(out: Path, n_agents: int, hosts: tuple[str, ...] = ("127.0.0.1",),
                     days: int = 30) -> None:
    """A CA and a certificate per role, valid for ``hosts`` (IP addresses or names)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    out.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.UTC)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "decoynet run CA")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now - dt.timedelta(minutes=5))
          .not_valid_after(now + dt.timedelta(days=days))
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .sign(ca_key, hashes.SHA256()))
    pem = serialization.Encoding.PEM
    (out / "ca.pem").write_bytes(ca.public_bytes(pem))
    _write_private(out / "ca.key", ca_key.private_bytes(
        pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()))
    sans: list[x509.GeneralName] = [x509.DNSName("localhost")]
    for h in hosts:
        try:
            sans.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            sans.append(x509.DNSName(h))
    for role in roles(n_agents):
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (x509.CertificateBuilder()
                .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, role)]))
                .issuer_name(ca_name).public_key(key.public_key())
                .serial_number(x509.random_serial_number())
                .not_valid_before(now - dt.timedelta(minutes=5))
                .not_valid_after(now + dt.timedelta(days=days))
                .add_extension(x509.SubjectAlternativeName(sans), critical=False)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]),
                               critical=False)
                .sign(ca_key, hashes.SHA256()))
        (out / f"{role}.pem").write_bytes(cert.public_bytes(pem))
        _write_private(out / f"{role}.key", key.private_bytes(
            pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()))


def access_control(run: str, n_agents: int) -> dict[str, Any]:
    """The access-control section shared by every role of the run."""
    k = Keys(run)
    members = [r for r in roles(n_agents) if r != "watcher"]
    every = [*members, "watcher"]
    rules: list[dict[str, Any]] = [
        {"id": "subscribe", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                      "liveliness_query"], "key_exprs": [k.everything]},
        {"id": "send", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "liveliness_token"], "key_exprs": [k.everything]},
        {"id": "from-world", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "liveliness_token"],
         "key_exprs": [k.world_all, k.alive_world]},
        {"id": "from-router", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "delete", "liveliness_token"], "key_exprs": [k.everything]},
        {"id": "to-watcher", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "liveliness_token"], "key_exprs": [k.everything]},
    ]
    policies: list[dict[str, Any]] = [
        {"id": "everyone", "rules": ["subscribe"], "subjects": every},
        {"id": "members-send", "rules": ["send"], "subjects": members},
        {"id": "world", "rules": ["from-world"], "subjects": ["world"]},
        # The world's session is the run's router: it forwards what it accepted.
        {"id": "router", "rules": ["from-router"], "subjects": ["router", "world"]},
        # The watcher hears the run (what its router forwards to it) and sends nothing.
        {"id": "watcher", "rules": ["to-watcher"], "subjects": ["watcher"]},
    ]
    for i in range(n_agents):
        rules.append({"id": f"from-agent-{i}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put", "liveliness_token"],
                      "key_exprs": [f"{k.root}/agent/{i}/**", k.alive_agent(i),
                                    k.ready_agent(i)]})
        policies.append({"id": f"agent-{i}", "rules": [f"from-agent-{i}"],
                         "subjects": [f"agent-{i}"]})
    subjects = [{"id": r, "cert_common_names": [r]} for r in every]
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def role_config(out: Path, role: str, run: str, n_agents: int) -> dict[str, Any]:
    """The Zenoh config of one role: mutual TLS with its certificate, and the ACL."""
    tls = {
        "root_ca_certificate": str((out / "ca.pem").resolve()),
        "listen_private_key": str((out / f"{role}.key").resolve()),
        "listen_certificate": str((out / f"{role}.pem").resolve()),
        "connect_private_key": str((out / f"{role}.key").resolve()),
        "connect_certificate": str((out / f"{role}.pem").resolve()),
        "enable_mtls": True,
        "verify_name_on_connect": False,
    }
    return {"transport": {"link": {"tls": tls}}, "access_control": access_control(run, n_agents)}


def check_issued(out: Path, roles_: list[str]) -> None:
    """Refuse role certificates in ``out`` that its ``ca.pem`` did not issue (files of two
    ``secure init``s side by side), naming them: TLS would refuse them only after a wait."""
    from cryptography import x509
    from cryptography.exceptions import InvalidSignature

    ca = x509.load_pem_x509_certificate((out / "ca.pem").read_bytes())
    strangers = []
    for role in roles_:
        cert = x509.load_pem_x509_certificate((out / f"{role}.pem").read_bytes())
        try:
            cert.verify_directly_issued_by(ca)
        except (ValueError, TypeError, InvalidSignature):
            strangers.append(f"{role}.pem")
    if strangers:
        raise UsageError(f"{out}: {', '.join(strangers)} were not issued by its ca.pem "
                         f"(credentials of another `decoynet secure init`); make them all "
                         f"anew with `decoynet secure init {out} --force`")


#: The files of a credentials folder: the CA's and each role's.
CREDENTIAL_GLOBS = ("ca.pem", "ca.key", "world.*", "router.*", "watcher.*", "agent-*.pem",
                    "agent-*.key", "agent-*.json5")


def init(
    out: Path, run: str, n_agents: int, hosts: tuple[str, ...] = ("127.0.0.1",),
    force: bool = False,
) -> list[Path]:
    """``decoynet secure init``: credentials and a Zenoh config per role.

    A folder that already holds credentials is refused unless ``force``, which first
    removes every credential file there, so that no certificate of an older CA is left
    beside the new ones.
    """
    old = sorted({p for pattern in CREDENTIAL_GLOBS for p in out.glob(pattern)})
    if old and not force:
        raise UsageError(f"{out} already holds credentials ({len(old)} files, e.g. "
                         f"{old[0].name}); pass --force to replace them all")
    for path in old:
        path.unlink()
    make_credentials(out, n_agents, hosts)
    paths = []
    for role in roles(n_agents):
        path = out / f"{role}.json5"
        path.write_text(json.dumps(role_config(out, role, run, n_agents), indent=2) + "\n")
        paths.append(path)
    return paths
