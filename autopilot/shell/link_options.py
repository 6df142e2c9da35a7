"""Where the MAVLink links bind and send: ``--bind``, ``--insecure``, ``--gcs-target``, ``--api-target``.

Shared by ``python -m sitl`` and ``python -m autopilot`` (and passed through by ``sitl.split`` and
``sitl.fleet``).  Loopback by default.  As PX4's ``mavlink start -o PORT -t HOST``:

* ``--bind HOST`` (default ``127.0.0.1``): the local address of both links (ports 18570+N and 14580+N).
  A non-loopback bind without a signing key is refused unless ``--insecure`` is given; with
  ``--insecure`` the vehicle sends ``Insecure: links bound to HOST without signing`` once a minute.
* ``--gcs-target HOST:PORT`` (default ``127.0.0.1:14550``) and ``--api-target HOST:PORT`` (default
  ``127.0.0.1:14540+N``): where each link sends before (and besides) the peers it learns.

Malformed values are one-line errors (``argparse.ArgumentTypeError`` / the ``check_*`` return value).
"""
from __future__ import annotations

import argparse
import errno
import ipaddress
import re
import socket

DEFAULT_BIND = "127.0.0.1"
_HOSTNAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                       r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


def resolve_host(host: str) -> str:
    """An IPv4 address for ``host`` (an IPv4 literal, or a name looked up once).

    Parameters
    ----------
    host : str
        ``127.0.0.1``, ``0.0.0.0``, ``localhost``, ``gcs.example``...

    Returns
    -------
    str
        Dotted IPv4 address.

    Raises
    ------
    ValueError
        If ``host`` is neither an IPv4 literal nor a hostname that resolves (one-line message).
    """
    try:
        return str(ipaddress.IPv4Address(host))
    except ValueError:
        pass
    if not _HOSTNAME.match(host) or host.replace(".", "").isdigit():
        raise ValueError(f"{host!r} is not an IPv4 address or host name")
    try:
        return socket.gethostbyname(host)
    except OSError:
        raise ValueError(f"host {host!r} does not resolve") from None


def parse_target(text: str, option: str = "--gcs-target") -> tuple[str, int]:
    """``HOST:PORT`` -> (IPv4 address, port).

    Parameters
    ----------
    text : str
        The option's value.
    option : str
        The option's name, for the error message.

    Returns
    -------
    tuple of (str, int)
        Resolved IPv4 address and UDP port 1..65535.

    Raises
    ------
    argparse.ArgumentTypeError
        One line naming the option and the value.
    """
    host, sep, port = text.strip().rpartition(":")
    try:
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError("expected HOST:PORT with PORT 1..65535")
        return resolve_host(host), int(port)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"{option} {text!r}: {e}") from None


def parse_bind(text: str) -> str:
    """``--bind HOST`` -> IPv4 address (raises argparse.ArgumentTypeError with one line)."""
    try:
        return resolve_host(text.strip())
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"--bind {text!r}: {e}") from None


def is_loopback(addr: str) -> bool:
    """True for 127.0.0.0/8 (an IPv4 address as from :func:`resolve_host`)."""
    try:
        return ipaddress.IPv4Address(addr).is_loopback
    except ValueError:
        return False


def add_link_arguments(ap: argparse.ArgumentParser) -> None:
    """Add ``--bind``, ``--insecure``, ``--gcs-target``, ``--api-target`` to a parser."""
    ap.add_argument("--bind", type=parse_bind, default=DEFAULT_BIND,
                    help="local address of the MAVLink links (default 127.0.0.1; non-loopback needs a signing "
                         "key or --insecure)")
    ap.add_argument("--insecure", action="store_true",
                    help="allow a non-loopback --bind without signing (warned about in STATUSTEXT each minute)")
    ap.add_argument("--gcs-target", type=lambda t: parse_target(t, "--gcs-target"), default=None,
                    metavar="HOST:PORT", help="where the GCS link sends (default 127.0.0.1:14550)")
    ap.add_argument("--api-target", type=lambda t: parse_target(t, "--api-target"), default=None,
                    metavar="HOST:PORT", help="where the API link sends (default 127.0.0.1:14540+N)")


def has_signing_key(args) -> bool:
    """Whether signing is in force: a key was given (``--signing-key`` / ``--signing-passphrase``) and at least
    one link's ``--signing`` policy is not ``off`` (a key with every link off signs nothing)."""
    if not (getattr(args, "signing_key", None) or getattr(args, "signing_passphrase", None)):
        return False
    from autopilot.mavlink.signing import SigningConfigError, SigningPolicy, parse_policies
    try:
        policies = parse_policies(getattr(args, "signing", "") or "")
    except SigningConfigError:
        return True          # the signing options' own check reports the malformed policy
    return any(p is not SigningPolicy.OFF for p in policies.values())


def check_bind(args) -> str | None:
    """The one-line refusal for a non-loopback ``--bind`` without a signing key or ``--insecure``, else None."""
    bind = getattr(args, "bind", DEFAULT_BIND)
    if is_loopback(bind) or has_signing_key(args) or getattr(args, "insecure", False):
        return None
    return (f"--bind {bind}: refusing to bind the MAVLink links to a non-loopback address without signing "
            "(give --signing-key/--signing-passphrase, or --insecure)")


def insecure_host(args) -> str | None:
    """The bind address to warn about (non-loopback, no signing key), or None."""
    bind = getattr(args, "bind", DEFAULT_BIND)
    return None if is_loopback(bind) or has_signing_key(args) else bind


def format_target(target: tuple[str, int]) -> str:
    """(host, port) -> ``HOST:PORT``."""
    return f"{target[0]}:{target[1]}"


def link_argv(args) -> list[str]:
    """The link options of ``args`` as command-line words for a child process (only those given).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by a parser with :func:`add_link_arguments`.

    Returns
    -------
    list of str
        ``["--bind", HOST, "--insecure", "--gcs-target", "H:P", "--api-target", "H:P"]`` or a subset.
    """
    out = []
    if getattr(args, "bind", DEFAULT_BIND) != DEFAULT_BIND:
        out += ["--bind", args.bind]
    if getattr(args, "insecure", False):
        out.append("--insecure")
    for opt, target in (("--gcs-target", getattr(args, "gcs_target", None)),
                        ("--api-target", getattr(args, "api_target", None))):
        if target is not None:
            out += [opt, format_target(target)]
    return out


def vehicle_ports(instance: int, sim_only: bool = False) -> list[tuple[str, int, str]]:
    """The local ports a vehicle process holds: (protocol, port, role) for the one-line errors.

    Parameters
    ----------
    instance : int
        Instance N.
    sim_only : bool
        ``python -m sitl --sim-only``: the simulator's TCP port instead of the MAVLink links.

    Returns
    -------
    list of tuple of (str, int, str)
        E.g. ``[("UDP", 18570+N, "GCS link"), ("UDP", 14580+N, "API link")]``.
    """
    if sim_only:
        return [("TCP", 4560 + instance, "simulator link")]
    return [("UDP", 18570 + instance, "GCS link"), ("UDP", 14580 + instance, "API link")]


def probe_ports(bind_host: str, ports) -> str | None:
    """Fail fast, before the slow start-up: the first of ``ports`` another process holds, as one line.

    Each port is bound for a moment and released (the real bind later still reports a port taken in
    between).  UDP without ``SO_REUSEADDR`` (as the links bind); TCP with it (as the simulator listens).

    Parameters
    ----------
    bind_host : str
        Local IPv4 address.
    ports : iterable of (str, int, str)
        (protocol, port, role), as from :func:`vehicle_ports`.

    Returns
    -------
    str or None
        ``"UDP port 18573 (GCS link) already in use"``, or None if all are free.
    """
    for proto, port, role in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM if proto == "UDP" else socket.SOCK_STREAM)
        try:
            if proto == "TCP":
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((bind_host, port))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                return f"{proto} port {port} ({role}) already in use"
        finally:
            s.close()
    return None
