"""``python -m autopilot.tools.zenoh_echo 'hexa/1/**'``: watch the zenoh bus, with rates.

    python -m autopilot.tools.zenoh_echo 'hexa/1/**' [--connect tcp/127.0.0.1:7447] [--interval 1]
    python -m autopilot.tools.zenoh_echo 'hexa/*/sim/ground_truth' --connect tcp/127.0.0.1:7447 --connect tcp/127.0.0.1:7448
    python -m autopilot.tools.zenoh_echo 'hexa/1/fmu/out/vehicle_status' --raw      # every sample, decoded

Every ``--interval`` wall seconds it prints one line per key: messages per wall second, records per
second of *simulation* time (from the records' ``timestamp_us``), payload size and the newest record's
first fields.  Liveliness tokens (``hexa/<id>/alive/<component>``) are shown as they appear and vanish.
Defaults are loopback-only: peer mode, scouting off, connect to ``tcp/127.0.0.1:7447`` (vehicle instance
0); in peer mode a watcher sees only the sessions it is connected to, so give one ``--connect`` per
vehicle of a fleet (``tcp/127.0.0.1:7447+N``), or point all of them at one router.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time

from autopilot import bus_encoding as enc


def parse_args(argv=None):
    ap = argparse.ArgumentParser(prog="python -m autopilot.tools.zenoh_echo", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("key", nargs="?", default="hexa/**", help="key expression (default hexa/**)")
    ap.add_argument("--connect", action="append", default=[], help="endpoint (default tcp/127.0.0.1:7447); repeatable")
    ap.add_argument("--listen", default=None, help="also listen on this endpoint")
    ap.add_argument("--zenoh-config", default=None, help="zenoh JSON5 config file (replaces the defaults)")
    ap.add_argument("--interval", type=float, default=1.0, help="seconds between rate tables")
    ap.add_argument("--raw", action="store_true", help="print every sample decoded instead of rate tables")
    ap.add_argument("--fields", type=int, default=4, help="fields of the newest record shown per key")
    ap.add_argument("--duration", type=float, default=None, help="exit after this many seconds")
    ap.add_argument("--json", action="store_true", help="rate tables as one JSON object per line")
    return ap.parse_args(argv)


def config(args):
    import zenoh
    if args.zenoh_config:
        try:
            conf = zenoh.Config.from_file(args.zenoh_config)
        except Exception as e:
            raise SystemExit(f"zenoh_echo: --zenoh-config {args.zenoh_config}: {' '.join(str(e).split())[:300]}")
        if args.connect:
            conf.insert_json5("connect/endpoints", json.dumps(args.connect))
        return conf
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([args.listen] if args.listen else []))
    conf.insert_json5("connect/endpoints", json.dumps(args.connect or ["tcp/127.0.0.1:7447"]))
    return conf


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def summary(rec: dict, n: int) -> str:
    items = [(k, v) for k, v in rec.items() if k not in ("timestamp_us", "timestamp_sample_us")][:n]
    return " ".join(f"{k}={_fmt(v)}" for k, v in items)


class Stats:
    def __init__(self):
        self.lock = threading.Lock()
        self.keys: dict[str, dict] = {}

    def add(self, key: str, payload: bytes, now: float) -> None:
        try:
            sch, recs = enc.decode(payload)
            err = None
        except Exception as e:
            sch, recs, err = None, [], str(e)
        with self.lock:
            s = self.keys.get(key)
            if s is None:
                s = self.keys[key] = {"n": 0, "n_tot": 0, "recs": 0, "bytes": 0, "ts0": None, "ts1": None,
                                      "last": None, "err": None, "schema": None, "carry": False}
            s["n"] += 1
            s["n_tot"] += 1
            s["bytes"] = len(payload)
            if err:
                s["err"] = err
                return
            s["schema"] = sch.name
            s["recs"] += len(recs)
            ts = recs[-1].get("timestamp_us")
            if ts is not None:
                if s["ts0"] is None:
                    s["ts0"] = recs[0].get("timestamp_us")
                s["ts1"] = ts
            s["last"] = recs[-1]

    def table(self, dt: float, fields: int):
        rows = []
        with self.lock:
            for key in sorted(self.keys):
                s = self.keys[key]
                sim_hz = None
                n_int = s["recs"] if s["carry"] else s["recs"] - 1     # intervals covered by this window
                if s["ts0"] is not None and s["ts1"] is not None and s["ts1"] > s["ts0"] and n_int > 0:
                    sim_hz = n_int / ((s["ts1"] - s["ts0"]) * 1e-6)
                rows.append({"key": key, "hz": s["n"] / dt if dt > 0 else 0.0, "sim_hz": sim_hz,
                             "bytes": s["bytes"], "total": s["n_tot"],
                             "last": summary(s["last"], fields) if s["last"] else (s["err"] or "")})
                s["n"] = 0
                s["recs"] = 0
                s["ts0"] = s["ts1"]
                s["carry"] = s["ts1"] is not None
        return rows


def main(argv=None) -> int:
    args = parse_args(argv)
    import zenoh
    try:
        session = zenoh.open(config(args))
    except Exception as e:
        print(f"zenoh_echo: zenoh open failed: {' '.join(str(e).split())[:300]}", file=sys.stderr)
        return 2
    stats = Stats()
    out_lock = threading.Lock()

    def on_sample(sample):
        key = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        if args.raw:
            try:
                sch, recs = enc.decode(payload)
                text = " | ".join(" ".join(f"{k}={_fmt(v)}" for k, v in r.items()) for r in recs)
            except Exception as e:
                text = f"<{len(payload)} B: {e}>"
            with out_lock:
                print(f"{key}: {text}", flush=True)
        else:
            stats.add(key, payload, time.monotonic())

    def on_alive(sample):
        kind = "appeared" if sample.kind == zenoh.SampleKind.PUT else "gone"
        with out_lock:
            print(f"[alive] {sample.key_expr} {kind}", flush=True)

    sub = session.declare_subscriber(args.key, on_sample)
    alive_key = args.key if "alive" in args.key else "hexa/*/alive/**"
    try:
        lsub = session.liveliness().declare_subscriber(alive_key, on_alive, history=True)
    except Exception:
        lsub = None
    running = {"on": True}

    def stop(signum, frame):
        running["on"] = False
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    t_start = last = time.monotonic()
    print(f"zenoh_echo: {args.key} via {', '.join(args.connect or ['tcp/127.0.0.1:7447'])} "
          f"(encoding v{enc.ENCODING_VERSION})", flush=True)
    while running["on"]:
        time.sleep(min(0.1, args.interval))
        now = time.monotonic()
        if args.duration is not None and now - t_start >= args.duration:
            running["on"] = False
        if args.raw or (now - last < args.interval and running["on"]):
            continue
        rows = stats.table(now - last, args.fields)
        last = now
        with out_lock:
            if args.json:
                print(json.dumps({"t": round(now - t_start, 3), "topics": rows}), flush=True)
            else:
                print(f"--- {args.key}  t={now - t_start:.1f} s  {len(rows)} keys")
                for r in rows:
                    sim = f"{r['sim_hz']:7.1f}" if r["sim_hz"] is not None else "      -"
                    print(f"{r['key']:<48} {r['hz']:7.1f} Hz  sim {sim} Hz  {r['bytes']:4d} B  {r['last']}")
                sys.stdout.flush()
    for s in (sub, lsub):
        try:
            if s is not None:
                s.undeclare()
        except Exception:
            pass
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
