"""Small helpers shared by the MAVSDK ground scripts (in the shape of PX4's AutopilotTester).

    async with connected(url) as (mavsdk, drone):
        tel = TelemetryAsync(drone)
        await wait_healthy(tel)

Every wait takes a timeout in wall seconds and raises :class:`ScriptError` (one line) when it runs out;
:func:`run` turns a ScriptError or a MAVSDK error into one ``error: ...`` line and exit status 1.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
import time

import mavsdk
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

__all__ = ["DEFAULT_URL", "ArgumentParser", "ScriptError", "url_for_instance", "add_connection_args", "resolve_url",
           "connect",
           "connected", "wait_healthy", "wait_in_air", "wait_landed", "wait_disarmed", "wait_altitude",
           "wait_until", "first", "quiet_mavsdk_log", "run", "describe_error"]

API_PORT_BASE = 14540          # PX4 SITL instance N sends its API link to 127.0.0.1:14540+N
DEFAULT_URL = f"udpin://127.0.0.1:{API_PORT_BASE}"


class ScriptError(RuntimeError):
    """A step of a ground script failed; the message is the one line printed on exit."""


def url_for_instance(instance: int) -> str:
    """MAVSDK URL for the API link of SITL instance N (``udpin://127.0.0.1:14540+N``)."""
    return f"udpin://127.0.0.1:{API_PORT_BASE + int(instance)}"


class ArgumentParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (``prog: error: ...``) and exit status 2; and, for scripts with
    the connection arguments, MAVSDK's own log goes quiet unless ``--verbose``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")

    def parse_args(self, args=None, namespace=None):
        ns = super().parse_args(args, namespace)
        if getattr(ns, "verbose", True) is False:
            quiet_mavsdk_log()
        return ns


def add_connection_args(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--url", default=None, help=f"MAVSDK connection URL (default {DEFAULT_URL})")
    g.add_argument("--instance", type=int, default=None, help="SITL instance N: connect to udpin://127.0.0.1:14540+N")
    ap.add_argument("--connect-timeout", type=float, default=30.0, help="seconds to wait for the autopilot")
    ap.add_argument("--verbose", action="store_true", help="show MAVSDK's own log lines")
    return ap


def resolve_url(args) -> str:
    if getattr(args, "url", None):
        return args.url
    if getattr(args, "instance", None) is not None:
        return url_for_instance(args.instance)
    return DEFAULT_URL


def quiet_mavsdk_log(path: str | None = None) -> None:
    """Keep MAVSDK's log lines off the terminal (into ``path`` if given; errors still go to stderr)."""
    f = open(path, "a", buffering=1) if path else None

    def on_log(level, message, file, line):
        if f is not None:
            f.write(f"{time.strftime('%H:%M:%S')} {level.name:5} {message}\n")
        elif level.name in ("ERR", "ERROR"):
            print(f"mavsdk: {message}", file=sys.stderr)
        return True

    mavsdk.log_subscribe(on_log)
    quiet_mavsdk_log.handler = (on_log, f)  # keep references alive


def describe_error(e: BaseException) -> str:
    """One short line for an exception; MAVSDK errors as ``RESULT (origin)``."""
    result, origin = getattr(e, "result", None), getattr(e, "origin", None)
    if result is not None and origin is not None:
        return f"{type(e).__name__} {getattr(result, 'name', result)} ({origin})"
    if isinstance(e, ScriptError):
        return str(e)
    text = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
    return text if len(text) <= 200 else text[:197] + "..."


# ------------------------------------------------------------------------------------------ connecting
async def connect(url: str = DEFAULT_URL, timeout: float = 30.0):
    """Open a GROUND_STATION MAVSDK on ``url`` and wait for the first autopilot.

    Returns ``(mavsdk, drone)``; call ``mavsdk.destroy()`` when done (or use :func:`connected`)."""
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await m.add_any_connection(url)
        drone = await m.first_autopilot(timeout_s=timeout)
    except BaseException:
        m.destroy()
        raise
    if drone is None:
        m.destroy()
        raise ScriptError(f"no autopilot on {url} within {timeout:g} s (is the SITL running?)")
    return m, drone


@contextlib.asynccontextmanager
async def connected(url: str = DEFAULT_URL, timeout: float = 30.0):
    m, drone = await connect(url, timeout)
    try:
        yield m, drone
    finally:
        m.destroy()


# ------------------------------------------------------------------------------------------ waiting
async def first(agen, pred=lambda v: True, timeout: float = 30.0, what: str = "condition"):
    """The first value of a MAVSDK subscription for which ``pred`` is true; ScriptError after ``timeout``."""
    async def go():
        async for v in agen:
            if pred(v):
                return v
    try:
        return await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        raise ScriptError(f"timed out after {timeout:g} s waiting for {what}") from None
    finally:
        with contextlib.suppress(Exception):
            await agen.aclose()


async def wait_until(pred, timeout: float, what: str, poll: float = 0.1):
    """Poll an async predicate until true; ScriptError after ``timeout`` wall seconds."""
    end = time.monotonic() + timeout
    while True:
        with contextlib.suppress(Exception):
            if await pred():
                return
        if time.monotonic() >= end:
            raise ScriptError(f"timed out after {timeout:g} s waiting for {what}")
        await asyncio.sleep(poll)


async def wait_healthy(tel, timeout: float = 30.0) -> None:
    """Global position ok, home ok and armable (what MAVSDK examples wait for before arming)."""
    async def ok():
        h = await tel.health()
        return h.is_global_position_ok and h.is_home_position_ok and h.is_armable
    await wait_until(ok, timeout, "health (global position, home position, armable)", poll=0.2)


async def wait_in_air(tel, timeout: float = 30.0) -> None:
    await first(tel.subscribe_in_air(), bool, timeout, "in_air")


async def wait_landed(tel, timeout: float = 60.0) -> None:
    await first(tel.subscribe_in_air(), lambda v: not v, timeout, "landed (in_air false)")


async def wait_disarmed(tel, timeout: float = 60.0) -> None:
    await first(tel.subscribe_armed(), lambda v: not v, timeout, "disarmed")


async def retry_on_timeout(call, tries: int = 3, say=None):
    """``await call()``, again when MAVSDK reports TIMEOUT (its own sends of the command went unanswered, as on a
    host too loaded to answer within MAVSDK's 0.5 s), up to ``tries`` times in all, as QGroundControl retries
    a command; any other failure, or the last timeout, is raised.  For commands that are safe to repeat
    (arm, land, return, mode changes).

    Parameters
    ----------
    call : callable
        No arguments, returns an awaitable (``act.land``).
    tries : int
        Attempts in all.
    say : callable or None
        ``say(text)`` for a line per retry.
    """
    for k in range(1, tries + 1):
        try:
            return await call()
        except Exception as e:
            if getattr(getattr(e, "result", None), "name", "") != "TIMEOUT" or k == tries:
                raise
            if say is not None:
                say(f"{getattr(call, '__name__', 'command')}(): no answer (MAVSDK TIMEOUT), sending again ({k + 1}/{tries})")


async def land_and_wait_disarmed(act, tel, timeout: float = 60.0) -> None:
    """Land where the vehicle is and wait until it has disarmed (PX4 auto-disarms after touchdown)."""
    print("landing")
    await retry_on_timeout(act.land, say=print)
    await wait_disarmed(tel, timeout)
    print("landed and disarmed")


async def wait_altitude(tel, alt_m: float, tol: float = 0.5, timeout: float = 30.0):
    """Wait until the relative altitude is within ``tol`` of ``alt_m``; returns the Position."""
    return await first(tel.subscribe_position(), lambda p: abs(p.relative_altitude_m - alt_m) <= tol, timeout,
                       f"relative altitude {alt_m:g} +- {tol:g} m")


# ------------------------------------------------------------------------------------------ running
def run(main, *args) -> int:
    """``asyncio.run(main(*args))``; a failure becomes one ``error: ...`` line on stderr and status 1."""
    try:
        rc = asyncio.run(main(*args))
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # MAVSDK raises one error class per plugin
        print(f"error: {describe_error(e)}", file=sys.stderr)
        return 1
    return int(rc or 0)
