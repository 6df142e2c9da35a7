"""The MAVLink side of a vehicle process (shell): UDP links, encoding, tlogs, link liveness.

With a log directory each link has its own QGroundControl-style tlog, ``<label><N>_<stamp>_gcs.tlog``
and ``..._api.tlog``: every frame the link sent (once, whatever the number of peers) and every frame it
received, so pymavlink's tools read a flight as a ground station on that link saw it.

Used by ``python -m sitl`` (simulator and flight stack in one process) and by ``python -m autopilot``
(the flight stack alone, against a simulator over PX4's simulator API).  Owns the sockets; the
vehicle's protocol logic is the sans-I/O :class:`~autopilot.mavlink.vehicle_link.MavlinkVehicle`.
"""
from __future__ import annotations

import os
import select
import shutil
import tempfile
import time

from autopilot.mavlink.codec import Codec
from autopilot.mavlink.vehicle_link import MavlinkVehicle
from autopilot.shell.endpoint import TlogWriter, UdpLink
from autopilot.shell.ftp_files import SandboxFS
from autopilot.shell.log_store import UlogDirectory
from autopilot.stack_io import LinkState

OFFBOARD_WALL_FLOOR_S = 0.3
DLL_WALL_FLOOR_S = 1.2
INSECURE_WARN_PERIOD_S = 60.0     # wall time between two "Insecure: ..." STATUSTEXTs (--insecure)
# wall time one service spends reading and handling one link's datagrams (then telemetry and heartbeats
# go out, the rest waits in the kernel buffer): a flood of datagrams cannot hold the heartbeats off
RX_BUDGET_S = 0.02


class LinkService:
    def __init__(self, stack, params, instance: int, mav_type: int, *, bind_host: str = "127.0.0.1",
                 remote_host: str = "127.0.0.1", log_dir: str | None = None, label: str = "sitl",
                 signing=None, gcs_target: tuple[str, int] | None = None,
                 api_target: tuple[str, int] | None = None, insecure_host: str | None = None,
                 ftp_root: str | None = None):
        self.instance = instance
        self.sysid = instance + 1
        self.stack = stack
        self.params = params
        self.vehicle = MavlinkVehicle(stack, params, self.sysid, 1, mav_type)
        self.codec = Codec(self.sysid, 1)
        self.links = {"gcs": UdpLink("gcs", (bind_host, 18570 + instance), gcs_target or (remote_host, 14550))}
        try:      # ports held exclusively: a second vehicle on them gets PortInUseError
            self.links["api"] = UdpLink("api", (bind_host, 14580 + instance),
                                        api_target or (remote_host, 14540 + instance))
        except OSError:
            self.links["gcs"].close()
            raise
        # one readiness check over every link's socket per service (no read attempted on a quiet socket)
        self._rx_poll = None
        self._rx_fds = {name: link.sock.fileno() for name, link in self.links.items()}
        if hasattr(select, "poll"):
            self._rx_poll = select.poll()
            for fd in self._rx_fds.values():
                self._rx_poll.register(fd, select.POLLIN)
        self._links_sent = None         # (stack, LinkState) last handed to the stack by update_liveness
        # --insecure on a non-loopback bind without signing: warn the ground station once a wall minute
        self.insecure_host = insecure_host
        self._next_insecure_warn = 0.0
        self.tlogs: dict[str, TlogWriter] = {}      # link name -> its tlog (empty: no log directory)
        self.tlog_paths: dict[str, str] = {}
        if log_dir:
            os.makedirs(log_dir, exist_ok=True)
            stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
            for name in self.links:
                self.tlog_paths[name] = os.path.join(log_dir, f"{label}{instance}_{stamp}_{name}.tlog")
                self.tlogs[name] = TlogWriter(self.tlog_paths[name])
        self.text_hook = None           # text_hook(severity, text): every STATUSTEXT sent by statustext()
        self._open_files(ftp_root, log_dir)
        self.rx_messages = 0
        self.handler_errors = 0
        self.log = lambda text: None
        # MAVLink 2 signing (autopilot.shell.signing_service.SigningConfig), None = off: no per-frame cost
        self.signing = None
        if signing is not None:
            from autopilot.shell.signing_service import SigningService
            self.signing = SigningService(signing, self.sysid, log=lambda text: self.log(text))

    def _open_files(self, ftp_root: str | None, log_dir: str | None) -> None:
        """MAVLink FTP root and log store: ``ftp_root``, else ``log_dir``, else a temporary directory
        (removed by :meth:`close`); logs are the ``.ulg`` files under ``<log_dir or root>/log``.
        ``self.files.mount(path, bytes_provider)`` adds generated read-only files."""
        self._ftp_tmp = None
        root = ftp_root or log_dir
        if root is None:
            root = self._ftp_tmp = tempfile.mkdtemp(prefix=f"sitl{self.instance}-ftp-")
        self.ftp_root = root
        self.files = SandboxFS(root)
        self.log_store = UlogDirectory(os.path.join(log_dir or root, "log"))
        self.vehicle.attach_files(self.files, self.log_store)

    def rebind(self, stack) -> None:
        """Serve a new flight stack (after a reboot) on the same links, parameters and stored mission."""
        self.stack = stack
        self.vehicle.rebind(stack)

    def take_reboot_request(self) -> bool:
        """True once after the vehicle accepted a reboot command (its ACK already sent): rebuild the stack."""
        if self.vehicle.reboot_requested:
            self.vehicle.reboot_requested = False
            return True
        return False

    def sockets(self):
        return [l.sock for l in self.links.values()]

    def describe(self) -> str:
        g, a = self.links["gcs"], self.links["api"]
        return (f"GCS udp {g.sock.getsockname()[0]}:{g.sock.getsockname()[1]} -> {g.default_remote[0]}:{g.default_remote[1]}, "
                f"API udp {a.sock.getsockname()[0]}:{a.sock.getsockname()[1]} -> {a.default_remote[0]}:{a.default_remote[1]}"
                + (f", tlogs {', '.join(self.tlog_paths.values())}" if self.tlogs else "")
                + f", ftp root {self.ftp_root}"
                + (f", {self.signing.describe()}" if self.signing is not None else "")
                + (f", INSECURE: bound to {self.insecure_host} without signing" if self.insecure_host else ""))

    def send(self, outs, wall: float) -> None:
        """Encode each message once and send it to its link's targets (one datagram per message, as PX4).

        Parameters
        ----------
        outs : list of Out
            Messages and their destination: ``peer`` None = every link, a link name = that link's
            targets, ``(link name, address)`` = that peer only.
        wall : float
            Wall clock, s (monotonic): each link's targets are looked up once per call (the peer table
            expires at ``wall`` on the first look; later looks at the same ``wall`` find the same set).
        """
        if not outs:
            return
        sg = self.signing
        tlogs = self.tlogs
        links = self.links
        of_link: dict = {}              # link name -> (link, its targets now, its socket's sendto, its tlog)
        for frame, peer in self.codec.frames(outs):      # every frame first: the same bytes and order
            if peer is None or isinstance(peer, str):
                for name in (links if peer is None else (peer,)):
                    ent = of_link.get(name)
                    if ent is None:
                        link = links[name]
                        targets = link.targets(wall)
                        ent = of_link[name] = (link, targets, link.sock.sendto,
                                               tlogs[name] if tlogs and targets else None)
                    link, targets, sendto, tlog = ent
                    f = frame if sg is None else sg.frame(name, frame)
                    for addr in targets:          # UdpLink.send, written out
                        try:
                            sendto(f, addr)
                            link.tx_datagrams += 1
                        except OSError:
                            link.send_errors += 1
                    if tlog is not None:
                        tlog.write(f)
            else:
                name, addr = peer
                f = frame if sg is None else sg.frame(name, frame)
                links[name].send(f, addr)
                if tlogs:
                    tlogs[name].write(f)

    def service(self, t_us: int, wall: float) -> None:
        """Receive and handle every link's datagrams, update link liveness, send the periodic traffic.

        Parameters
        ----------
        t_us : int
            Vehicle (simulation) time now, us.
        wall : float
            Wall clock now, s (monotonic).
        """
        v = self.vehicle
        sg = self.signing
        rx = self._rx_poll
        if rx is None:
            ready = {self._rx_fds[name] for name in self.links}
        else:
            ready = rx.poll(0)
            if ready:
                ready = {fd for fd, _ev in ready}
        if ready:
            fds = self._rx_fds
            for name, link in self.links.items():
                if fds[name] not in ready:
                    continue
                for addr, msg, _raw in link.receive(wall, budget_s=RX_BUDGET_S):
                    self.rx_messages += 1
                    if self.tlogs:
                        try:
                            self.tlogs[name].write(bytes(msg.get_msgbuf()))
                        except Exception:
                            pass
                    if sg is not None and not sg.admit(name, addr, msg, v.st.armed):
                        continue          # refused by signing, or a SETUP_SIGNING (never handed on)
                    try:
                        outs = v.handle(msg, t_us, wall, (name, addr), name)
                    except Exception as e:     # never let one message take the receive loop down
                        self.handler_errors += 1
                        self.log(f"error handling {msg.get_type()}: {type(e).__name__}: {e}")
                        continue
                    if outs:
                        self.send(outs, wall)
        self.update_liveness(t_us, wall)
        outs = v.poll(t_us, wall)
        if outs:
            self.send(outs, wall)
        if sg is not None:
            for severity, text in sg.poll(wall):
                self.statustext(severity, text, wall)
        if self.insecure_host is not None and wall >= self._next_insecure_warn:
            self._next_insecure_warn = wall + INSECURE_WARN_PERIOD_S
            self.statustext(4, f"Insecure: links bound to {self.insecure_host} without signing", wall)

    def update_liveness(self, t_us: int, wall: float) -> None:
        """Offboard and data-link loss: simulation time, with a wall-time floor (link liveness is wall time)."""
        v, p = self.vehicle, self.params
        of_t = p["COM_OF_LOSS_T"]
        offboard_lost = (t_us - v.offboard_rx_sim_us > of_t * 1e6) and (wall - v.offboard_rx_wall > OFFBOARD_WALL_FLOOR_S)
        if v.gcs_heartbeat_wall is None:
            gcs_lost = False
        else:
            dl = p["COM_DL_LOSS_T"]
            gcs_lost = (t_us - v.gcs_heartbeat_sim_us > dl * 1e6) and (wall - v.gcs_heartbeat_wall > DLL_WALL_FLOOR_S)
        # handed over only when it changed (the stack keeps the last one: an equal value changes nothing)
        sent = getattr(self, "_links_sent", None)
        if sent is None or sent[0] is not self.stack or sent[1] != (gcs_lost, offboard_lost):
            self._links_sent = (self.stack, (gcs_lost, offboard_lost))
            self.stack.set_link_state(LinkState(gcs_lost, offboard_lost))

    def statustext(self, severity: int, text: str, wall: float) -> None:
        if self.text_hook is not None:
            self.text_hook(severity, text)
        self.send(self.vehicle.statustext(severity, text, wall), wall)

    def summary(self) -> str:
        """One line of link counters since start, logged at :meth:`close`.

        Returns
        -------
        str
            e.g. ``link: rx 1200 datagrams, 1100 messages, handler errors 0, parser dropped 45 (bad_crc 10,
            unknown_id 5, truncated 20, errors 10), garbage bytes 900`` and, with signing,
            ``, signing refused 30 (unsigned 28, bad_signature 2, ...), accepted signed 70``.
        """
        totals = {}
        datagrams = 0
        for link in self.links.values():
            datagrams += link.rx_datagrams
            for k, n in link.parser_stats().as_dict().items():
                totals[k] = totals.get(k, 0) + n
        reasons = ("bad_crc", "unknown_id", "truncated", "errors")
        text = (f"link: rx {datagrams} datagrams, {self.rx_messages} messages, handler errors {self.handler_errors}, "
                f"parser dropped {sum(totals[r] for r in reasons)} ("
                + ", ".join(f"{r} {totals[r]}" for r in reasons) + f"), garbage bytes {totals['garbage_bytes']}")
        if self.signing is not None:
            st = self.signing.gate.stats
            text += (f", signing refused {sum(st.refused.values())} ("
                     + ", ".join(f"{r.value} {n}" for r, n in st.refused.items())
                     + f"), accepted signed {st.accepted_signed}")
        return text

    def close(self) -> None:
        """Log the counters (:meth:`summary`), persist the signing state, close the sockets and the tlog."""
        self.log(self.summary())
        if self.signing is not None:
            self.signing.close()
        for l in self.links.values():
            l.close()
        for t in self.tlogs.values():
            t.close()
        self.vehicle.ftp.reset()
        self.log_store.close()
        if self._ftp_tmp is not None:
            shutil.rmtree(self._ftp_tmp, ignore_errors=True)
