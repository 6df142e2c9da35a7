"""MAVLink 2 signing in a vehicle process (shell): command-line flags, key file, state file, wall clock.

The pure part is :class:`~autopilot.mavlink.signing_gate.SigningGate`; this module gives it the time
(``time.time()`` as a signing timestamp), reads the key, and is the only writer of the state file.

Flags (``python -m sitl`` and ``python -m autopilot``)::

    --signing gcs=POLICY,api=POLICY   off | sign_only | required per link (default: both off)
    --signing-key FILE                the 32-byte key as 64 hex digits; FILE must be mode 0600
    --signing-passphrase TEXT         key = SHA-256(TEXT), MAVProxy's ``signing setup`` convention
    --signing-state FILE              timestamps (and a SETUP_SIGNING key); default
                                      LOG_DIR/signing-N.json or ~/.cache/hexa-sitl/signing-N.json

The state file (JSON, mode 0600, written atomically at most once per second of wall time while it
changes, at once after a SETUP_SIGNING, and on close) holds our last outgoing timestamp and the last
accepted timestamp per stream, so frames recorded before a restart are still replays after it.  A key
set by SETUP_SIGNING (or signing turned off by an all-zero key) is stored there too, together with the
fingerprint of the command-line key it replaced: it applies at the next start as long as the same
command-line key is given (a new ``--signing-key``/``--signing-passphrase`` wins).
"""
from __future__ import annotations

import ipaddress
import json
import os
import stat
import time
from dataclasses import dataclass

from autopilot.mavlink.signing import (SigningConfigError, SigningPolicy, key_from_hex, key_from_passphrase, key_id,
                                       parse_policies, signing_timestamp)
from autopilot.mavlink.signing_gate import SigningGate

STATE_WRITE_S = 1.0          # wall seconds between two state-file writes while the state changes
SEVERITY_NOTICE = 5          # MAV_SEVERITY_NOTICE


def add_signing_arguments(ap) -> None:
    """Add ``--signing``, ``--signing-key``, ``--signing-passphrase``, ``--signing-state`` to a parser.

    Parameters
    ----------
    ap : argparse.ArgumentParser
        The parser of ``python -m sitl`` or ``python -m autopilot``.
    """
    ap.add_argument("--signing", default="", metavar="gcs=POLICY,api=POLICY",
                    help="MAVLink 2 signing per link: off | sign_only | required (default: both off)")
    ap.add_argument("--signing-key", default=None, metavar="FILE", help="signing key: 64 hex digits, file mode 0600")
    ap.add_argument("--signing-passphrase", default=None, metavar="TEXT",
                    help="signing key = SHA-256 of TEXT (MAVProxy's 'signing setup TEXT')")
    ap.add_argument("--signing-state", default=None, metavar="FILE",
                    help="signing timestamps file (default LOG_DIR/signing-N.json or ~/.cache/hexa-sitl/signing-N.json)")


@dataclass(frozen=True)
class SigningConfig:
    """What the command line asked for.

    Attributes
    ----------
    policies : dict of str to SigningPolicy
        Policy per link.
    key : bytes or None
        The command-line key (32 bytes).
    state_path : str
        The state file.
    """
    policies: dict
    key: bytes | None
    state_path: str


def read_key_file(path: str) -> bytes:
    """The key in a file of 64 hex digits; the file must not be readable by group or others (mode 0600).

    Parameters
    ----------
    path : str
        The key file.

    Returns
    -------
    bytes
        The 32-byte key.

    Raises
    ------
    SigningConfigError
        Missing/unreadable file, a mode other than 0600 (or 0400), or bad content; the message names the file.
    """
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
        if mode & 0o077:
            raise SigningConfigError(f"--signing-key {path}: mode {mode:04o}, must be 0600 (chmod 600 {path})")
        with open(path, encoding="ascii", errors="replace") as f:
            text = f.read(4096)
    except OSError as e:
        raise SigningConfigError(f"--signing-key {path}: {e.strerror or e}") from None
    try:
        return key_from_hex(text)
    except SigningConfigError as e:
        raise SigningConfigError(f"--signing-key {path}: {e}") from None


def default_state_path(instance: int, log_dir: str | None) -> str:
    """``LOG_DIR/signing-N.json``, or ``~/.cache/hexa-sitl/signing-N.json`` without a log directory.

    Parameters
    ----------
    instance : int
        The vehicle instance N.
    log_dir : str or None
        ``--log-dir``.

    Returns
    -------
    str
        The path.
    """
    base = log_dir or os.path.join(os.path.expanduser("~"), ".cache", "hexa-sitl")
    return os.path.join(base, f"signing-{instance}.json")


def signing_config_from_args(args, instance: int, log_dir: str | None) -> SigningConfig | None:
    """The signing configuration from parsed flags; None when every link is ``off`` and no key is given.

    Parameters
    ----------
    args : argparse.Namespace
        With ``signing``, ``signing_key``, ``signing_passphrase``, ``signing_state``.
    instance : int
        The vehicle instance (default state file name).
    log_dir : str or None
        ``--log-dir`` (default state file location).

    Returns
    -------
    SigningConfig or None
        The configuration.

    Raises
    ------
    SigningConfigError
        One line for a person: bad policy text, bad key file, both key sources, or a policy that needs
        a key without one.
    """
    try:
        policies = parse_policies(args.signing or "")
    except SigningConfigError as e:
        raise SigningConfigError(f"--signing {e}") from None
    if args.signing_key and args.signing_passphrase:
        raise SigningConfigError("give --signing-key or --signing-passphrase, not both")
    key = None
    if args.signing_key:
        key = read_key_file(args.signing_key)
    elif args.signing_passphrase is not None:
        try:
            key = key_from_passphrase(args.signing_passphrase)
        except SigningConfigError as e:
            raise SigningConfigError(f"--signing-passphrase: {e}") from None
    needy = [f"{n}={p.value}" for n, p in policies.items() if p is not SigningPolicy.OFF]
    if needy and key is None:
        raise SigningConfigError(f"--signing {','.join(needy)} needs a key (--signing-key FILE or "
                                 "--signing-passphrase TEXT)")
    if not needy:
        return None
    return SigningConfig(policies, key, args.signing_state or default_state_path(instance, log_dir))


def is_loopback(addr) -> bool:
    """True for a loopback peer address ``(host, port)``.

    Parameters
    ----------
    addr : tuple
        ``(ip, port)`` as ``recvfrom`` returns it.

    Returns
    -------
    bool
        Whether the IP is a loopback address.
    """
    try:
        return ipaddress.ip_address(addr[0]).is_loopback
    except (ValueError, TypeError, IndexError):
        return False


class SigningService:
    """The signing gate of one vehicle process, with its clock and its state file.

    Parameters
    ----------
    cfg : SigningConfig
        Policies, command-line key, state file.
    sysid : int
        Our MAVLink system id.
    log : callable
        ``log(text)`` for one-line notes (state file problems, key source).
    """

    def __init__(self, cfg: SigningConfig, sysid: int, log=lambda text: None):
        self.cfg = cfg
        self.log = log
        self._base_id = key_id(cfg.key)
        state = self._load()
        key = cfg.key
        override, self._override = state.get("setup_key"), None
        self.key_source = "command line"
        if isinstance(override, dict) and override.get("base") == self._base_id:
            try:
                key = None if override.get("key_hex") is None else key_from_hex(override["key_hex"])
                self._override = override
                self.key_source = "SETUP_SIGNING" if key else "none: turned off by SETUP_SIGNING"
            except (SigningConfigError, TypeError):
                key = cfg.key
                log(f"signing: bad SETUP_SIGNING key in {cfg.state_path}: using the command-line key")
        self.gate = SigningGate(cfg.policies, key, sysid)
        self.gate.restore(state)
        self._next_write = 0.0
        self._write_failed = False

    def describe(self) -> str:
        """``"signing gcs=off api=required"`` for the start-up line."""
        return ("signing " + " ".join(f"{n}={p.value}" for n, p in self.cfg.policies.items())
                + f" (key {self.key_source}, state {self.cfg.state_path})")

    @staticmethod
    def now_ts() -> int:
        """The wall clock (``time.time()``) as a signing timestamp."""
        return signing_timestamp(time.time())

    def admit(self, link: str, addr, msg, armed: bool) -> bool:
        """True to hand a received message to the vehicle (see :meth:`SigningGate.admit`)."""
        return self.gate.admit(link, msg, self.now_ts(), peer_loopback=is_loopback(addr), armed=armed)

    def frame(self, link: str, frame: bytes) -> bytes:
        """The frame as ``link`` sends it (signed when the link signs)."""
        return self.gate.sign(link, frame, self.now_ts())

    def poll(self, wall: float) -> list[tuple[int, str]]:
        """STATUSTEXTs due now as ``(severity, text)``, and a state-file write when due.

        Parameters
        ----------
        wall : float
            Wall clock, s (``time.monotonic()``).

        Returns
        -------
        list of (int, str)
            Texts for :meth:`LinkService.statustext`.
        """
        g = self.gate
        if g.key_changed:
            g.key_changed = False
            self._override = {"base": self._base_id, "key_hex": None if g.key is None else g.key.hex()}
            self._next_write = 0.0
        if g.dirty and wall >= self._next_write:
            self.save()
            self._next_write = wall + STATE_WRITE_S
        return [(SEVERITY_NOTICE, t) for t in g.report(wall)]

    # ------------------------------------------------------------------ state file
    def _load(self) -> dict:
        path = self.cfg.state_path
        try:
            with open(path, encoding="utf-8") as f:
                state = json.load(f)
            return state if isinstance(state, dict) else {}
        except FileNotFoundError:
            return {}
        except (OSError, ValueError) as e:
            self.log(f"signing: cannot read {path} ({e}): starting with fresh timestamps")
            return {}

    def save(self) -> None:
        """Write the state file now (atomically, mode 0600); a failure is logged once."""
        g = self.gate
        state = {"version": 1, **g.snapshot()}
        if self._override is not None:
            state["setup_key"] = self._override
        path = self.cfg.state_path
        tmp = f"{path}.tmp"
        try:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump(state, f)
            os.replace(tmp, path)
            g.dirty = False
        except OSError as e:
            if not self._write_failed:
                self._write_failed = True
                self.log(f"signing: cannot write {path}: {e}")

    def close(self) -> None:
        """Persist the final timestamps."""
        self.save()
