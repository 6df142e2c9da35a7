"""Random MAVLink datagrams for fuzzing a vehicle (seeded, no I/O).

:meth:`FrameFuzzer.datagram` returns one datagram and its :class:`Kind`:

* ``random``: random bytes (1..300), sometimes starting with a MAVLink 1/2 magic byte;
* ``any_message``: a well-formed message of any type of the common dialect, every field random
  (enum fields mostly valid enum values), MAVLink 2 or (ids < 256) MAVLink 1;
* ``command``: the messages that change a vehicle's state, with plausible random contents:
  COMMAND_LONG/INT with random MAV_CMDs, SET_MODE, MISSION_* (upload, clear, set current, ack),
  PARAM_SET with real parameter names, SETUP_SIGNING, offboard setpoints, MANUAL_CONTROL, HEARTBEAT;
* ``mutated``: a valid frame with 1..4 header/payload bytes changed (or payload shortened/extended)
  and the length and CRC recomputed, so it passes the checksum;
* ``bad_crc``: a valid frame with one byte flipped; ``truncated``: a valid frame cut short;
* ``oversized``: several frames plus garbage in one datagram (300 bytes .. 64 KB);
* ``signed``: MAVLink 2 frames signed with a random wrong key (random link id and timestamp), or with
  the signed flag and 13 random signature bytes (CRC recomputed).
"""
from __future__ import annotations

import enum
import math
import random
import struct
import time

from pymavlink.dialects.v20 import common as M

HOME_LAT, HOME_LON = 47.397742, 8.545594
F32_SPECIAL = (math.nan, math.inf, -math.inf, 0.0, -0.0, 3.4e38, -3.4e38, 1e-45, 1.0, -1.0)
INT_RANGES = {"int8_t": (-2 ** 7, 2 ** 7 - 1), "uint8_t": (0, 2 ** 8 - 1), "int16_t": (-2 ** 15, 2 ** 15 - 1),
              "uint16_t": (0, 2 ** 16 - 1), "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
              "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1)}
STRUCT = {"int8_t": ("<b", 1), "uint8_t": ("<B", 1), "int16_t": ("<h", 2), "uint16_t": ("<H", 2),
          "int32_t": ("<i", 4), "uint32_t": ("<I", 4), "int64_t": ("<q", 8), "uint64_t": ("<Q", 8),
          "float": ("<f", 4), "double": ("<d", 8)}
MAV_CMDS = sorted(M.enums["MAV_CMD"].keys())
SIGNING_EPOCH_UNIX_S = 1420070400          # 2015-01-01, MAVLink 2 signing timestamps (10 us units)


class Kind(enum.Enum):
    """What a fuzz datagram is."""
    RANDOM = "random"
    ANY_MESSAGE = "any_message"
    COMMAND = "command"
    MUTATED = "mutated"
    BAD_CRC = "bad_crc"
    TRUNCATED = "truncated"
    OVERSIZED = "oversized"
    SIGNED = "signed"


WEIGHTS = ((Kind.RANDOM, 12), (Kind.ANY_MESSAGE, 24), (Kind.COMMAND, 24), (Kind.MUTATED, 14), (Kind.BAD_CRC, 5),
           (Kind.TRUNCATED, 8), (Kind.OVERSIZED, 3), (Kind.SIGNED, 10))


class _Null:
    def write(self, _b) -> None:
        pass


def _field_specs(cls) -> list:
    """(type, array length, enum name) per constructor argument of a pymavlink message class."""
    arrays = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    enums = getattr(cls, "fieldenums_by_name", {})
    return [(t, arrays.get(n, 0), enums.get(n)) for n, t in zip(cls.fieldnames, cls.fieldtypes)]


class FrameFuzzer:
    """Seeded generator of fuzz datagrams for one vehicle.

    Parameters
    ----------
    sysid : int
        The vehicle's system id (most targeted messages address it, some 0 or a random id).
    seed : int
        Random seed.
    param_names : list of str, optional
        Parameter names for PARAM_SET (the vehicle's own, read before the fuzz).
    """

    def __init__(self, sysid: int, seed: int = 1, param_names=None):
        self.r = random.Random(seed)
        self.sysid = sysid
        self.param_names = [n.encode() for n in (param_names or ["MIS_TAKEOFF_ALT", "MPC_XY_VEL_MAX", "COM_DL_LOSS_T"])]
        self.mav = M.MAVLink(_Null(), srcSystem=255, srcComponent=190)
        self.signer = M.MAVLink(_Null(), srcSystem=255, srcComponent=190)
        self.signer.signing.sign_outgoing = True
        self.classes = sorted(M.mavlink_map.values(), key=lambda c: c.id)
        self.specs = {c: _field_specs(c) for c in self.classes}
        self.enum_values = {name: sorted(vals) for name, vals in M.enums.items()}
        self.kinds = [k for k, _ in WEIGHTS]
        self.cum_weights = []
        acc = 0
        for _, w in WEIGHTS:
            acc += w
            self.cum_weights.append(acc)
        self.counts = {k: 0 for k in Kind}
        self.generator_errors = 0
        self._commands = [self._command_long, self._command_long, self._command_long, self._command_int,
                          self._set_mode, self._mission, self._mission, self._param, self._setup_signing,
                          self._setpoint, self._misc]

    # ------------------------------------------------------------------ values
    def _int(self, t: str) -> int:
        r = self.r
        x = r.random()
        if x < 0.3:
            lo, hi = INT_RANGES[t]
            return (lo, hi, 0, 1, min(hi, 2), max(lo, -1))[int(x * 20)]
        if x < 0.6:
            lo, hi = INT_RANGES[t]
            return min(hi, max(lo, int(r.random() * 201) - 100))
        fmt, size = STRUCT[t]
        return struct.unpack(fmt, r.randbytes(size))[0]

    def _float(self) -> float:
        r = self.r
        x = r.random()
        if x < 0.25:
            return F32_SPECIAL[int(x * 40)]
        if x < 0.6:
            return float(int(r.random() * 21) - 10)
        if x < 0.8:
            return struct.unpack("<f", r.randbytes(4))[0]      # any float32 bit pattern (NaNs, denormals)
        return r.uniform(-1e4, 1e4)

    def _value(self, t: str, n: int, enum_name):
        r = self.r
        if t == "char":
            return r.randbytes(int(r.random() * (max(1, n) + 1)))
        if n:
            x = r.random()
            if x < 0.2:
                return [0] * n
            if x < 0.4:
                return [self._value(t, 0, enum_name)] * n
            fmt, size = STRUCT[t]
            return list(struct.unpack(f"<{n}{fmt[1:]}", r.randbytes(n * size)))
        if enum_name and r.random() < 0.6:
            values = self.enum_values.get(enum_name)
            if values:
                v = values[int(r.random() * len(values))]
                lo, hi = INT_RANGES.get(t, (0, 2 ** 32 - 1))
                if lo <= v <= hi:
                    return v
        return self._float() if t in ("float", "double") else self._int(t)

    def _target(self) -> int:
        x = self.r.random()
        return self.sysid if x < 0.8 else (0 if x < 0.9 else self.r.randint(0, 255))

    def _param_float(self) -> float:
        r = self.r
        return r.choice((0.0, 1.0, -1.0, 2.0, 4.0, 6.0, 21196.0, 1e9, math.nan, math.inf, r.uniform(-100, 100)))

    def _lat_lon(self, as_int: bool):
        lat, lon = HOME_LAT + self.r.uniform(-0.002, 0.002), HOME_LON + self.r.uniform(-0.002, 0.002)
        return (int(lat * 1e7), int(lon * 1e7)) if as_int else (lat, lon)

    # ------------------------------------------------------------------ messages
    def any_message(self):
        cls = self.r.choice(self.classes)
        return cls(*[self._value(t, n, e) for t, n, e in self.specs[cls]])

    def _command_long(self):
        r, f = self.r, self._param_float
        cmd = r.choice(MAV_CMDS) if r.random() < 0.9 else r.randint(0, 65535)
        lat, lon = self._lat_lon(False)
        p = [f(), f(), f(), f(), lat if r.random() < 0.5 else f(), lon if r.random() < 0.5 else f(),
             r.uniform(-10, 50) if r.random() < 0.5 else f()]
        return M.MAVLink_command_long_message(self._target(), r.choice((1, 0, r.randint(0, 255))), cmd,
                                              r.randint(0, 3), *p)

    def _command_int(self):
        r, f = self.r, self._param_float
        cmd = r.choice(MAV_CMDS) if r.random() < 0.9 else r.randint(0, 65535)
        x, y = self._lat_lon(True) if r.random() < 0.7 else (self._int("int32_t"), self._int("int32_t"))
        return M.MAVLink_command_int_message(self._target(), 1, r.choice((0, 3, 5, 6, r.randint(0, 255))), cmd,
                                             0, r.randint(0, 1), f(), f(), f(), f(), x, y, r.uniform(-10, 50))

    def _set_mode(self):
        r = self.r
        custom = (r.randint(0, 9) << 16) | (r.randint(0, 9) << 24) if r.random() < 0.8 else self._int("uint32_t")
        return M.MAVLink_set_mode_message(self._target(), r.choice((1, 29, 157, 209, r.randint(0, 255))), custom)

    def _mission(self):
        r, t = self.r, self._target()
        mtype = r.choice((0, 0, 1, 2, 255, r.randint(0, 255)))
        x, y = self._lat_lon(True)
        k = r.randint(0, 7)
        if k == 0:
            return M.MAVLink_mission_count_message(t, 1, r.choice((0, 1, 3, 20, r.randint(0, 65535))), mtype)
        if k in (1, 2):
            cmd = r.choice((16, 20, 21, 22, 177, 178, 5001, 5002, 5003, 5004, 5100, r.choice(MAV_CMDS)))
            return M.MAVLink_mission_item_int_message(t, 1, r.randint(0, 5), r.choice((0, 2, 3, 6, 10, 1)), cmd,
                                                      r.randint(0, 1), 1, self._param_float(), self._param_float(),
                                                      0.0, math.nan, x, y, r.uniform(-5, 40), mtype)
        if k == 3:
            return M.MAVLink_mission_clear_all_message(t, 1, mtype)
        if k == 4:
            return M.MAVLink_mission_set_current_message(t, 1, r.randint(0, 5))
        if k == 5:
            return M.MAVLink_mission_ack_message(t, 1, r.randint(0, 15), mtype)
        if k == 6:
            return M.MAVLink_mission_request_int_message(t, 1, r.randint(0, 5), mtype)
        return M.MAVLink_mission_item_message(t, 1, r.randint(0, 5), 3, 16, 0, 1, 0, 1, 0, math.nan,
                                              x / 1e7, y / 1e7, 10.0, mtype)

    def _param(self):
        r = self.r
        if r.random() < 0.2:
            return M.MAVLink_param_request_list_message(self._target(), 1)
        name = r.choice(self.param_names) if r.random() < 0.8 else self._value("char", 16, None)
        return M.MAVLink_param_set_message(self._target(), r.choice((1, 0)), name, self._param_float(),
                                           r.choice((9, 6, 0, r.randint(0, 255))))

    def _setup_signing(self):
        r = self.r
        key = [0] * 32 if r.random() < 0.3 else list(r.randbytes(32))
        return M.MAVLink_setup_signing_message(self._target(), 1, key, r.choice((0, _now_ts(), self._int("uint64_t"))))

    def _setpoint(self):
        r, f = self.r, self._float
        if r.random() < 0.5:
            return M.MAVLink_set_position_target_local_ned_message(0, self._target(), 1, r.choice((1, 8, 9)),
                                                                   r.randint(0, 4095), *[f() for _ in range(11)])
        if r.random() < 0.5:
            return M.MAVLink_manual_control_message(self._target(), *[r.randint(-1000, 1000) for _ in range(4)],
                                                    r.randint(0, 65535))
        return M.MAVLink_set_attitude_target_message(0, self._target(), 1, r.randint(0, 255),
                                                     [f(), f(), f(), f()], f(), f(), f(), r.uniform(0, 1))

    def _misc(self):
        r = self.r
        if r.random() < 0.5:
            return M.MAVLink_heartbeat_message(r.choice((6, 2, 13, r.randint(0, 255))), r.choice((8, 12, 0)),
                                               r.randint(0, 255), self._int("uint32_t"), r.randint(0, 8), 3)
        return M.MAVLink_request_data_stream_message(self._target(), 1, r.randint(0, 12), r.randint(0, 100),
                                                     r.randint(0, 1))

    # ------------------------------------------------------------------ frames
    def _pack(self, msg, mav=None) -> bytes:
        r, mav = self.r, mav or self.mav
        mav.srcSystem = r.choice((255, 245, 1, 0, r.randint(1, 254)))
        mav.srcComponent = r.choice((190, 0, 1, r.randint(1, 254)))
        mav.seq = r.randint(0, 255)
        v1 = mav is self.mav and msg.get_msgId() < 256 and r.random() < 0.15
        return bytes(msg.pack(mav, force_mavlink1=v1))

    def valid_frame(self) -> bytes:
        """A packed message: half any type with random fields, half a state-changing one."""
        msg = self.any_message() if self.r.random() < 0.5 else self.r.choice(self._commands)()
        return self._pack(msg)

    def _mutated(self) -> bytes:
        r = self.r
        f = bytearray(self.valid_frame())
        v2 = f[0] == 0xFD
        hlen = 10 if v2 else 6
        head, payload = f[:hlen], f[hlen:hlen + f[1]]
        signed = v2 and bool(f[2] & 1)
        for _ in range(r.randint(1, 4)):
            x = r.random()
            if x < 0.6 and payload:
                payload[r.randrange(len(payload))] = r.randrange(256)
            elif x < 0.8:
                head[r.randrange(2, hlen)] = r.randrange(256)     # flags, seq, sysid, compid, msgid
            elif x < 0.9:
                payload = payload[:r.randint(0, len(payload))]
            else:
                payload += r.randbytes(r.randint(1, 20))
        payload = payload[:255]
        head[1] = len(payload)
        msgid = (head[7] | head[8] << 8 | head[9] << 16) if v2 else head[5]
        cls = M.mavlink_map.get(msgid)
        extra = cls.crc_extra if cls is not None else r.randrange(256)
        body = bytes(head[1:]) + bytes(payload)
        crc = M.x25crc(body)
        crc.accumulate(bytes((extra,)))
        out = bytes(head[:1]) + body + struct.pack("<H", crc.crc)
        if v2 and (signed or head[2] & 1):
            out += r.randbytes(13)
        return out

    def _signed(self) -> bytes:
        r = self.r
        if r.random() < 0.3:            # the signed flag and random signature bytes, CRC recomputed
            f = bytearray(self._pack(self.r.choice(self._commands)()))
            if f[0] != 0xFD:
                return bytes(f)
            f[2] |= 1
            crc = M.x25crc(bytes(f[1:10 + f[1]]))
            crc.accumulate(bytes((M.mavlink_map[f[7] | f[8] << 8 | f[9] << 16].crc_extra,)))
            return bytes(f[:10 + f[1]]) + struct.pack("<H", crc.crc) + r.randbytes(13)
        s = self.signer.signing
        s.secret_key = r.randbytes(32)
        s.link_id = r.randint(0, 255)
        s.timestamp = r.choice((0, _now_ts(), _now_ts() + r.randint(1, 10 ** 9), r.randint(0, 2 ** 48 - 1)))
        msg = self.any_message() if r.random() < 0.3 else r.choice(self._commands)()
        return self._pack(msg, self.signer)

    def datagram(self) -> tuple[bytes, Kind]:
        """One fuzz datagram and its kind (counted in ``counts``)."""
        r = self.r
        kind = r.choices(self.kinds, cum_weights=self.cum_weights)[0]
        try:
            data = self._make(kind)
        except Exception:                # a generator bug must not stop the fuzz: send random bytes
            self.generator_errors += 1
            kind, data = Kind.RANDOM, r.randbytes(r.randint(1, 300))
        self.counts[kind] += 1
        return data, kind

    def _make(self, kind: Kind) -> bytes:
        r = self.r
        if kind is Kind.RANDOM:
            head = r.choice((b"", b"", b"\xfd", b"\xfe", bytes((0xFD, r.randrange(256), 0, 0))))
            return head + r.randbytes(r.randint(1, 300))
        if kind is Kind.ANY_MESSAGE:
            return self._pack(self.any_message())
        if kind is Kind.COMMAND:
            return self._pack(r.choice(self._commands)())
        if kind is Kind.MUTATED:
            return self._mutated()
        if kind is Kind.BAD_CRC:
            f = bytearray(self.valid_frame())
            f[r.randrange(1, len(f))] ^= r.randint(1, 255)
            return bytes(f)
        if kind is Kind.TRUNCATED:
            f = self.valid_frame()
            return f[:r.randint(1, len(f) - 1)]
        if kind is Kind.OVERSIZED:
            size = r.randint(300, 65000 if r.random() < 0.05 else 4000)
            parts, n = [], 0
            while n < size:
                p = self.valid_frame() if r.random() < 0.6 else r.randbytes(r.randint(1, 300))
                parts.append(p)
                n += len(p)
            return b"".join(parts)[:65000]
        return self._signed()


def _now_ts() -> int:
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 1e5)
