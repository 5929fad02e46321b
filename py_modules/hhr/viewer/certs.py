"""Who may listen where, and a certificate to listen with: the viewer's and hhr-foxglove's shared
rules (docs/viewer.md): an address is local when it is loopback, and a server
bound beyond it without a certificate of its own gets a self-signed one, kept and reused while valid."""
from __future__ import annotations

import ipaddress
import os
from pathlib import Path


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def self_signed(cert_dir: Path, host: str) -> tuple[Path, Path, str]:
    """A self-signed certificate for this host (reused while valid, so a headset accepts it once).

    Returns (cert path, key path, SHA-256 fingerprint).
    """
    import datetime
    import socket

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    cert_p, key_p = cert_dir / "viewer-cert.pem", cert_dir / "viewer-key.pem"
    now = datetime.datetime.now(datetime.timezone.utc)
    names = {"localhost", socket.gethostname()}
    ips = {"127.0.0.1", "::1"}
    if not is_loopback(host) and host not in ("0.0.0.0", "::"):
        try:
            ipaddress.ip_address(host)
            ips.add(host)
        except ValueError:
            names.add(host)
    if cert_p.exists() and key_p.exists():
        cert = x509.load_pem_x509_certificate(cert_p.read_bytes())
        try:
            san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
            have = set(san.get_values_for_type(x509.DNSName)) | {str(i) for i in san.get_values_for_type(x509.IPAddress)}
        except x509.ExtensionNotFound:
            have = set()
        if cert.not_valid_after_utc > now + datetime.timedelta(days=1) and names | ips <= have:
            return cert_p, key_p, cert.fingerprint(hashes.SHA256()).hex(":")
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"hhr-viewer {socket.gethostname()}")])
    alt_names: list[x509.GeneralName] = [x509.DNSName(n) for n in sorted(names)]
    alt_names += [x509.IPAddress(ipaddress.ip_address(i)) for i in sorted(ips)]
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=365))
            .add_extension(x509.SubjectAlternativeName(alt_names), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(key, hashes.SHA256()))
    cert_dir.mkdir(parents=True, exist_ok=True)
    key_p.write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                        serialization.NoEncryption()))
    os.chmod(key_p, 0o600)
    cert_p.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return cert_p, key_p, cert.fingerprint(hashes.SHA256()).hex(":")
