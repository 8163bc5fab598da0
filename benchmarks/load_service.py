"""Load test of ``fosplan serve``: concurrent clients planning Table V's transports.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/load_service.py [--duration 600] [--clients 8] \
        [--workers 2] [--pool process] [--cloud encoded|list] [--out load.json]

Starts the service as a subprocess (a free port, a random bearer token, the embedded
model), makes one observation per package P11-P19 with the virtual cell (Table I, a
seeded pickup each), and runs ``--clients`` concurrent clients (httpx, asyncio), each
posting ``POST /v1/plan`` for the 54 (package, path) pairs of Table V in its own
shuffled order, over and over, for ``--duration`` seconds, with the default strategy
("optimized"). Reports the throughput, the latency percentiles (p50, p95, p99) of the
unrefined plans (the time-optimal trajectory already met the threshold), of the refined
ones and of all, the errors (any answer but 200, any transport failure), and the
resident memory of the service and its workers sampled every ``--sample-s`` seconds;
the throughput per minute shows whether it stays flat. Writes everything as JSON
(``--out``). The benchmark uses the testbed to make observations; the service it
measures does not.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

PACKAGES = tuple(f"P{k}" for k in range(11, 20))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _observations(seed: int, cloud: str) -> dict[str, dict]:
    """One observation document per evaluation package, its cloud inline."""
    from fosplan.data.cell_config import read_cell_config
    from fosplan.testbed import VirtualCell, table_one

    cfg = read_cell_config(None)
    cell = VirtualCell(cfg.build_robot(), gripper=cfg.gripper)
    specs = table_one()
    out = {}
    for k, name in enumerate(PACKAGES):
        obs = cell.pickup(specs[name], np.random.default_rng([seed, k])).observation
        pts = np.asarray(obs.point_cloud, dtype="<f8")
        pts = pts[np.isfinite(pts).all(axis=1)]
        inline = ({"encoding": "float64-le", "data_b64": base64.b64encode(pts.tobytes()).decode()}
                  if cloud == "encoded" else pts.tolist())
        out[name] = {"format": "fosplan-observation", "version": 3,
                     "package": obs.spec.to_dict(), "mass_estimate_kg": obs.mass_estimate_kg,
                     "point_cloud": inline}
    return out


def _service_rss_mb(pid: int) -> tuple[float, int]:
    """Resident memory of the service and its children, MB, and the process count."""
    import psutil

    try:
        root = psutil.Process(pid)
        procs = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return float("nan"), 0
    total = 0
    for p in procs:
        try:
            total += p.memory_info().rss
        except psutil.NoSuchProcess:
            pass
    return total / 1e6, len(procs)


async def _client(k: int, base: str, token: str, bodies: list[tuple[str, bytes]],
                  stop_at: float, rows: list[dict]) -> None:
    import httpx

    rng = np.random.default_rng(1000 + k)
    headers = {"authorization": f"Bearer {token}", "content-type": "application/json"}
    async with httpx.AsyncClient(base_url=base, timeout=60.0, headers=headers) as http:
        while time.monotonic() < stop_at:
            for i in rng.permutation(len(bodies)):
                if time.monotonic() >= stop_at:
                    return
                pair, body = bodies[i]
                t0 = time.monotonic()
                row: dict = {"client": k, "pair": pair, "t": t0}
                try:
                    r = await http.post("/v1/plan", content=body)
                    row["code"] = r.status_code
                    if r.status_code == 200:
                        doc = r.json()
                        row["status"] = doc["status"]
                        row["refined"] = bool(doc["refined_with"])
                        row["planning_s"] = doc["planning_time_s"]
                    else:
                        row["error"] = r.text[:200]
                except httpx.HTTPError as exc:
                    row["code"] = -1
                    row["error"] = f"{type(exc).__name__}: {exc}"[:200]
                row["latency_s"] = time.monotonic() - t0
                rows.append(row)


async def _sampler(pid: int, stop_at: float, every_s: float, samples: list[dict],
                   rows: list[dict]) -> None:
    t_start = time.monotonic()
    while True:
        rss, n = _service_rss_mb(pid)
        samples.append({"t_s": round(time.monotonic() - t_start, 1), "rss_mb": round(rss, 1),
                        "processes": n, "requests": len(rows)})
        if time.monotonic() >= stop_at:
            return
        await asyncio.sleep(min(every_s, max(0.0, stop_at - time.monotonic())))


def _percentiles(lat: list[float]) -> dict[str, float | int | None]:
    if not lat:
        return {"n": 0, "p50_ms": None, "p95_ms": None, "p99_ms": None, "max_ms": None}
    a = 1e3 * np.asarray(lat)
    return {"n": len(lat), "p50_ms": round(float(np.percentile(a, 50)), 2),
            "p95_ms": round(float(np.percentile(a, 95)), 2),
            "p99_ms": round(float(np.percentile(a, 99)), 2), "max_ms": round(float(a.max()), 2)}


def _wait_ready(base: str, proc: subprocess.Popen, limit_s: float = 180.0) -> float:
    import httpx

    t0 = time.monotonic()
    while time.monotonic() - t0 < limit_s:
        if proc.poll() is not None:
            raise SystemExit(f"the service exited with code {proc.returncode} while starting")
        try:
            if httpx.get(f"{base}/v1/health", timeout=2.0).json().get("status") == "ok":
                return time.monotonic() - t0
        except (httpx.HTTPError, ValueError):
            pass
        time.sleep(0.5)
    raise SystemExit(f"the service was not ready within {limit_s:g} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=600.0, help="seconds of load")
    ap.add_argument("--clients", type=int, default=8, help="concurrent clients")
    ap.add_argument("--workers", type=int, default=2, help="service workers per lane")
    ap.add_argument("--pool", choices=("process", "thread"), default="process")
    ap.add_argument("--cloud", choices=("encoded", "list"), default="encoded",
                    help="inline cloud as base64 float64 (encoded) or [[x, y, z], ...]")
    ap.add_argument("--seed", type=int, default=0, help="seeds the pickups")
    ap.add_argument("--sample-s", type=float, default=5.0, help="memory sampling period, s")
    ap.add_argument("--out", type=Path, default=None, help="JSON report")
    args = ap.parse_args(argv)

    from fosplan.planning import list_tasks

    observations = _observations(args.seed, args.cloud)
    bodies = [(f"{p}/{path}", json.dumps({"observation": observations[p], "path": path}).encode())
              for p in PACKAGES for path in list_tasks()]
    port, token = _free_port(), secrets.token_hex(24)
    env = dict(os.environ, FOSPLAN_TOKEN=token, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "fosplan.cli", "serve", "--port", str(port),
           "--workers", str(args.workers), "--pool", args.pool]
    base = f"http://127.0.0.1:{port}"
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        ready_s = _wait_ready(base, proc)
        rss0, nproc = _service_rss_mb(proc.pid)
        print(f"service ready in {ready_s:.1f} s: {nproc} processes, {rss0:.0f} MB; "
              f"{args.clients} clients for {args.duration:g} s", flush=True)
        rows: list[dict] = []
        samples: list[dict] = []

        async def run() -> None:
            stop_at = time.monotonic() + args.duration
            await asyncio.gather(
                _sampler(proc.pid, stop_at, args.sample_s, samples, rows),
                *(_client(k, base, token, bodies, stop_at, rows) for k in range(args.clients)))

        t0 = time.monotonic()
        asyncio.run(run())
        wall = time.monotonic() - t0
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    ok = [r for r in rows if r.get("code") == 200]
    errors = [r for r in rows if r.get("code") != 200]
    t_first = min((r["t"] for r in rows), default=0.0)
    minutes: dict[int, int] = {}
    for r in ok:
        minutes[int((r["t"] - t_first) // 60)] = minutes.get(int((r["t"] - t_first) // 60), 0) + 1
    report = {
        "command": " ".join(["python", "benchmarks/load_service.py", *(argv or sys.argv[1:])]),
        "machine": {"cpus": os.cpu_count(), "load_avg_at_end": os.getloadavg()},
        "clients": args.clients, "workers_per_lane": args.workers, "pool": args.pool,
        "cloud": args.cloud, "duration_s": round(wall, 1), "ready_s": round(ready_s, 1),
        "requests": len(rows), "ok": len(ok), "errors": len(errors),
        "error_examples": [r.get("error") for r in errors[:5]],
        "throughput_rps": round(len(ok) / wall, 2),
        "infeasible": sum(r.get("status") == "infeasible" for r in ok),
        "latency_unrefined": _percentiles([r["latency_s"] for r in ok if not r["refined"]]),
        "latency_refined": _percentiles([r["latency_s"] for r in ok if r["refined"]]),
        "latency_all": _percentiles([r["latency_s"] for r in ok]),
        "planning_unrefined": _percentiles([r["planning_s"] for r in ok if not r["refined"]]),
        "requests_per_minute": [minutes[k] for k in sorted(minutes)],
        "rss_mb": {"first": samples[0]["rss_mb"] if samples else None,
                   "last": samples[-1]["rss_mb"] if samples else None,
                   "max": max((s["rss_mb"] for s in samples), default=None),
                   "processes": samples[-1]["processes"] if samples else None},
        "memory_samples": samples,
    }
    summary = {k: v for k, v in report.items() if k != "memory_samples"}
    print(json.dumps(summary, indent=2))
    if args.out is not None:
        args.out.write_text(json.dumps(report, indent=2) + "\n")
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main())
