"""PX4 ULog files, written as the flight goes (shell: files and the wall clock live here).

:class:`UlogWriter` is the file format (https://docs.px4.io/main/en/dev_log/ulog_file_format.html):
header, flag bits, then the definitions section (formats ``F``, info ``I``, parameters ``P``, default
parameters ``Q``), then the data section (subscriptions ``A``, data ``D``, logged messages ``L``,
parameter changes ``P``).  Each message goes straight to a buffered file: nothing is kept in memory
but the file buffer.  :class:`FlightLogger` decides when files open and close (``SDLOG_MODE``, one log
per arming by default), names them as PX4 does (``DIR/log/YYYY-MM-DD/HH_MM_SS.ulg``, UTC) and feeds
them from each step's status (:mod:`autopilot.logging.ulog_recorder`).
"""
from __future__ import annotations

import os
import struct
import time

MAGIC = b"ULog\x01\x12\x35"
FILE_VERSION = 1
FILE_BUFFER_BYTES = 1 << 16
_STRUCT_CODE = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
                "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d", "bool": "?", "char": "c"}
_INFO_TYPES = {"int32_t": "<i", "uint32_t": "<I", "uint64_t": "<Q", "float": "<f"}


class TopicPacker:
    """Packs ``{field: value}`` records of one topic into ULog data messages.

    Parameters
    ----------
    msg_id : int
        The subscription's message id.
    fmt : str
        The topic's ULog format string (``"uint64_t timestamp;float[4] q;..."``).
    """

    def __init__(self, msg_id: int, fmt: str):
        codes, template, self.scalar, self.array = ["<HBH"], [], {}, {}
        fields = [f for f in fmt.split(";") if f]
        while fields and fields[-1].split(" ")[1].startswith("_padding"):
            fields.pop()            # PX4 does not write the trailing padding (pyulog expects it absent)
        for field in fields:
            typ, name = field.split(" ")
            n = 0
            if "[" in typ:
                typ, n = typ[:-1].split("[")
                n = int(n)
            if name.startswith("_padding"):
                codes.append(f"{n or 1}x")
                continue
            code = _STRUCT_CODE[typ]
            zero = False if code == "?" else (0.0 if code in "fd" else 0)
            if n:
                self.array[name] = (len(template), n)
                template += [zero] * n
                codes.append(f"{n}{code}")
            else:
                self.scalar[name] = len(template)
                template.append(zero)
                codes.append(code)
        self.struct = struct.Struct("".join(codes))
        self.header = (self.struct.size - 3, ord("D"), msg_id)
        self.template = list(self.header) + template
        self.scalar = {k: v + 3 for k, v in self.scalar.items()}
        self.array = {k: (a + 3, n) for k, (a, n) in self.array.items()}

    def pack(self, record: dict | tuple) -> bytes:
        """The data message (header included) of one record; fields not in ``record`` are zero.

        Parameters
        ----------
        record : dict or tuple
            Field name -> value (array fields as a sequence of their full length), or a tuple of every
            value in field order (arrays flattened, trailing padding left out).

        Returns
        -------
        bytes
        """
        if record.__class__ is tuple:
            return self.struct.pack(*self.header, *record)
        vals = self.template.copy()
        scalar = self.scalar
        for k, v in record.items():
            j = scalar.get(k)
            if j is not None:
                vals[j] = v
            else:
                a, n = self.array[k]
                vals[a:a + n] = v
        return self.struct.pack(*vals)


class UlogWriter:
    """One ULog file, streamed: definitions first, then data as it comes.

    Parameters
    ----------
    path : str
        The file to create (must not exist).
    t_us : int
        Vehicle time of the log start, us (the header timestamp).
    """

    def __init__(self, path: str, t_us: int):
        self.path = path
        self.f = open(path, "xb", buffering=FILE_BUFFER_BYTES)
        self.bytes_written = 0
        self._put(MAGIC + bytes([FILE_VERSION]) + struct.pack("<Q", t_us))
        # flag bits: compat bit 0 = default parameters (Q) present; no incompat flags, no appended data
        self._msg(b"B", bytes([1] + [0] * 15) + struct.pack("<3Q", 0, 0, 0))

    def _put(self, b: bytes) -> None:
        self.f.write(b)
        self.bytes_written += len(b)

    def _msg(self, kind: bytes, payload: bytes) -> None:
        self._put(struct.pack("<H", len(payload)) + kind + payload)

    def format(self, name: str, fmt: str) -> None:
        """Define a message format (``F``).

        Parameters
        ----------
        name : str
            Format (topic) name.
        fmt : str
            Field list, ``"type name;type[n] name;..."``.
        """
        self._msg(b"F", f"{name}:{fmt}".encode())

    def info(self, key: str, value, typ: str | None = None) -> None:
        """An information message (``I``): a string (``char[n]``) or a number of type ``typ``.

        Parameters
        ----------
        key : str
            Info name (``sys_name``, ``ver_sw``, ...).
        value : str or int or float
            The value.
        typ : str or None
            ULog type for numbers (``int32_t``, ``uint32_t``, ``uint64_t``, ``float``); None for strings.
        """
        if typ is None:
            data = str(value).encode()
            key_b = f"char[{len(data)}] {key}".encode()
        else:
            data = struct.pack(_INFO_TYPES[typ], value)
            key_b = f"{typ} {key}".encode()
        self._msg(b"I", bytes([len(key_b)]) + key_b + data)

    def parameter(self, name: str, value: float, is_int: bool, default_types: int | None = None) -> None:
        """A parameter value (``P``), or its default (``Q``) when ``default_types`` is given.

        Parameters
        ----------
        name : str
            Parameter name.
        value : float
            Value (an int32 when ``is_int``).
        is_int : bool
            INT32 parameter (else FLOAT).
        default_types : int or None
            For ``Q``: bit 0 system default, bit 1 current-setup default.
        """
        key = f"{'int32_t' if is_int else 'float'} {name}".encode()
        data = struct.pack("<i", int(value)) if is_int else struct.pack("<f", float(value))
        body = bytes([len(key)]) + key + data
        if default_types is None:
            self._msg(b"P", body)
        else:
            self._msg(b"Q", bytes([default_types]) + body)

    def add_logged(self, msg_id: int, name: str, multi_id: int = 0) -> None:
        """Subscribe a topic (``A``): its data messages carry ``msg_id``.

        Parameters
        ----------
        msg_id : int
            Message id used by the data messages.
        name : str
            Format (topic) name.
        multi_id : int
            Instance of the topic.
        """
        self._msg(b"A", struct.pack("<BH", multi_id, msg_id) + name.encode())

    def data(self, message: bytes) -> None:
        """Packed data messages (:meth:`TopicPacker.pack`, one or several joined).

        Parameters
        ----------
        message : bytes
            Header and payload of each message.
        """
        self.f.write(message)
        self.bytes_written += len(message)

    def logging(self, severity: int, t_us: int, text: str) -> None:
        """A logged message (``L``), as PX4 logs its console output and STATUSTEXTs.

        Parameters
        ----------
        severity : int
            MAV_SEVERITY (0 emergency .. 7 debug), written as PX4's level '0'..'7'.
        t_us : int
            Vehicle time, us.
        text : str
            The text.
        """
        level = ord("0") + max(0, min(7, int(severity)))
        self._msg(b"L", struct.pack("<BQ", level, t_us) + text.encode(errors="replace"))

    def flush(self) -> None:
        """Hand the buffered bytes to the operating system (readers see a complete prefix)."""
        self.f.flush()

    def close(self) -> None:
        """Flush and close the file."""
        if not self.f.closed:
            self.f.close()


def ulog_path(log_dir: str, wall_unix_s: float) -> str:
    """A new log file's path, PX4's layout ``DIR/log/YYYY-MM-DD/HH_MM_SS.ulg`` (UTC), made unique.

    Parameters
    ----------
    log_dir : str
        The vehicle's log directory.
    wall_unix_s : float
        UTC time of the log start, s since the Unix epoch.

    Returns
    -------
    str
        A path that does not exist yet (``HH_MM_SS_N.ulg`` when another log started in the same second);
        its directory is created.
    """
    tm = time.gmtime(wall_unix_s)
    d = os.path.join(log_dir, "log", time.strftime("%Y-%m-%d", tm))
    os.makedirs(d, exist_ok=True)
    base = os.path.join(d, time.strftime("%H_%M_%S", tm))
    path, n = base + ".ulg", 0
    while os.path.exists(path):
        n += 1
        path = f"{base}_{n}.ulg"
    return path
