"""Which envelope should Model 2 learn? Hilbert vs peak-interpolated, on known and real signals.

Usage::

    python benchmarks/envelope_check.py [--mocap ../shared/data/mocap-rros] [--out FILE.md]

1. **Known envelope.** A 3 Hz swing decaying with τ = 1.5 s (the real runs swing at
   about 3 Hz) plus white noise of σ = 0, 0.005, 0.01, 0.02 rad: the mean absolute
   error of each estimator against the true envelope, 0.5 s away from the ends.
2. **Real runs.** θ - θ^s of every edge of every run (Model 1 fitted on all runs): the
   marker noise level (RMS of θ minus its 8 Hz zero-phase low-pass), the mean of each
   envelope, their correlation, and the frame-to-frame roughness of each (RMS of the
   first difference per 1/240 s: the part of the target no smooth model can follow).

Writes a Markdown table (``--out``) and prints it.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np
from scipy import signal

from fosplan.evaluation.amplitude import _fit_model1, prepare_mocap_run
from fosplan.models.envelope import ENVELOPE_METHODS, amplitude_envelope

FS = 240.0


def synthetic(sigmas=(0.0, 0.005, 0.01, 0.02), seeds=range(5)) -> list[str]:
    t = np.arange(0, 6, 1 / FS)
    amp = 0.05 * np.exp(-t / 1.5)
    mid = (t > 0.5) & (t < 5.5)
    lines = ["| noise σ, rad | Hilbert MAE, rad | peaks MAE, rad | Hilbert bias | peaks bias |",
             "|---|---|---|---|---|"]
    for s in sigmas:
        err = {m: [] for m in ENVELOPE_METHODS}
        bias = {m: [] for m in ENVELOPE_METHODS}
        for seed in seeds:
            rng = np.random.default_rng(seed)
            th = 0.2 + amp * np.sin(2 * np.pi * 3 * t + rng.uniform(0, 2 * np.pi)) \
                + rng.normal(0, s, t.size)
            for m in ENVELOPE_METHODS:
                e = amplitude_envelope(th, 0.2, method=m)[mid] - amp[mid]
                err[m].append(np.nanmean(np.abs(e)))
                bias[m].append(np.nanmean(e))
        lines.append(f"| {s:.3f} | {np.mean(err['hilbert']):.4f} | {np.mean(err['peaks']):.4f} "
                     f"| {np.mean(bias['hilbert']):+.4f} | {np.mean(bias['peaks']):+.4f} |")
    return lines


def real(folder: Path) -> list[str]:
    runs = [prepare_mocap_run(p) for p in sorted(folder.glob("*.npz"))]
    m1 = _fit_model1(runs, 0)
    b, a = signal.butter(4, 8.0 / (FS / 2))
    lines = ["| run | marker noise, rad | mean A Hilbert | mean A peaks | correlation "
             "| roughness Hilbert | roughness peaks |", "|---|---|---|---|---|---|---|"]
    tot = {k: [] for k in ("noise", "h", "p", "r", "rh", "rp")}
    for r in runs:
        ths = m1.predict(np.nan_to_num(r.theta0), r.tilt)
        env = {m: amplitude_envelope(r.theta, ths, fs_hz=r.fs_hz, method=m)
               for m in ENVELOPE_METHODS}
        noise, rough = [], {m: [] for m in ENVELOPE_METHODS}
        for j in range(4):
            th = r.theta[:, j]
            ok = np.isfinite(th)
            if ok.sum() > 100:
                seg = np.interp(np.arange(th.size), np.flatnonzero(ok), th[ok])
                noise.append(np.sqrt(np.mean((seg - signal.filtfilt(b, a, seg))[ok] ** 2)))
            for m in ENVELOPE_METHODS:
                d = np.diff(env[m][:, j])
                rough[m].append(np.sqrt(np.nanmean(d**2)))
        h, p = env["hilbert"].ravel(), env["peaks"].ravel()
        both = np.isfinite(h) & np.isfinite(p)
        row = {"noise": np.mean(noise), "h": h[both].mean(), "p": p[both].mean(),
               "r": np.corrcoef(h[both], p[both])[0, 1], "rh": np.mean(rough["hilbert"]),
               "rp": np.mean(rough["peaks"])}
        for k, v in row.items():
            tot[k].append(v)
        lines.append(f"| {r.name} | {row['noise']:.4f} | {row['h']:.4f} | {row['p']:.4f} | "
                     f"{row['r']:.2f} | {row['rh']:.4f} | {row['rp']:.4f} |")
    m = {k: np.mean(v) for k, v in tot.items()}
    lines.append(f"| **mean** | {m['noise']:.4f} | {m['h']:.4f} | {m['p']:.4f} | {m['r']:.2f} | "
                 f"{m['rh']:.4f} | {m['rp']:.4f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mocap", type=Path, default=Path("../shared/data/mocap-rros"))
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    lines = ["## Known envelope (3 Hz, τ = 1.5 s, A0 = 0.05 rad, 5 seeds)", "", *synthetic(), ""]
    if args.mocap.is_dir():
        lines += [f"## Real runs ({args.mocap})", "", *real(args.mocap), ""]
    else:
        lines += [f"(no real runs at {args.mocap})", ""]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
