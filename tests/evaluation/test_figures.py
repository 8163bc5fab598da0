"""Report figures: valid PNGs, shape and value errors, atomic replacement, Table V summary."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib.figure
import numpy as np
import pytest

from fosplan.errors import ShapeError, ValidationError
from fosplan.evaluation.figures import planning as fig_planning
from fosplan.evaluation.figures import (
    plot_curvature_amplitude,
    plot_fos_profile,
    plot_joint_speeds,
    plot_transport_times,
    transport_time_summary,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: A rendered 120-dpi figure with axes, lines and text is tens of kB; a blank or
#: truncated file is far below this.
MIN_PNG_BYTES = 10_000

T = 60
LIMITS = np.radians([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])


def _t() -> np.ndarray:
    return np.linspace(0.0, 2.0, T)


def _fos(rng: np.random.Generator) -> np.ndarray:
    t = _t()[:, None]
    return 1.4 + 0.3 * np.cos(2 * np.pi * t / 2.0 + np.arange(4)) + 0.01 * rng.standard_normal(
        (T, 4))


def _curvature() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = _t()[:, None]
    static = 0.05 * np.tanh(3 * t) * (1 + 0.1 * np.arange(4))
    amp = 0.02 * np.exp(-t) * (1 + 0.2 * np.arange(4))
    theta = static + amp * np.sin(2 * np.pi * 4 * t)
    theta[20:25, 1] = np.nan  # a gap: the line breaks
    amp = amp.copy()
    amp[30:33, :] = np.nan
    return theta, static, amp


def _profiles() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for name, duration in (("fast", 1.0), ("conservative", 2.0), ("optimized", 1.4)):
        t = np.linspace(0.0, duration, 40)
        shape = np.sin(np.pi * t / duration)[:, None]
        out[name] = (t, -0.9 * LIMITS[None, :] * shape / duration)
    return out


def _rows() -> list[dict]:
    rows = []
    for task, cons in (("tau1", 4.0), ("tau2", 5.0), ("tau3", 3.0)):
        for k, pkg in enumerate(("P11", "P12", "P13")):
            rows.append({"task": task, "package": pkg, "fast_s": cons / 2,
                         "conservative_s": cons, "optimized_s": cons * (0.7 + 0.05 * k),
                         "oracle_s": cons * (0.6 + 0.05 * k) if k != 1 else None})
    rows[-1]["optimized_s"] = None  # an infeasible plan: a missing value, not an error
    return rows


def _draw_all(tmp_path: Path) -> dict[str, Callable[[Path], Path]]:
    rng = np.random.default_rng(0)
    fos = _fos(rng)
    theta, static, amp = _curvature()
    return {
        "fos": lambda out: plot_fos_profile(_t(), fos, 1.06, out, title="synthetic",
                                            std=np.full((T, 4), 0.05), lower=fos - 0.1),
        "curvature": lambda out: plot_curvature_amplitude(_t(), theta, static, amp, out),
        "joints": lambda out: plot_joint_speeds(_profiles(), LIMITS, out, title="τ1"),
        "transport": lambda out: plot_transport_times(_rows(), out),
    }


KINDS = ("fos", "curvature", "joints", "transport")


def _assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > MIN_PNG_BYTES
    import matplotlib.pyplot as plt

    img = plt.imread(path)  # decodes the whole file: not truncated
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600


@pytest.mark.parametrize("kind", KINDS)
def test_writes_a_valid_png_and_closes_the_figure(tmp_path: Path, kind: str) -> None:
    import matplotlib.pyplot as plt

    out = tmp_path / f"{kind}.png"
    before = set(plt.get_fignums())
    assert _draw_all(tmp_path)[kind](out) == out
    _assert_png(out)
    assert set(plt.get_fignums()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


@pytest.mark.parametrize("kind", KINDS)
def test_existing_file_survives_a_failed_write(tmp_path: Path, kind: str,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib.pyplot as plt

    out = tmp_path / "figure.png"
    out.write_bytes(b"old content")
    draw = _draw_all(tmp_path)[kind]

    def failing_savefig(self, fh, **kwargs) -> None:
        fh.write(PNG_SIGNATURE + b"half a figure")  # partial bytes, then a crash
        raise RuntimeError("disk full")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", failing_savefig)
    before = set(plt.get_fignums())
    with pytest.raises(RuntimeError, match="disk full"):
        draw(out)
    assert out.read_bytes() == b"old content"
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]  # no temporary left
    assert set(plt.get_fignums()) == before  # closed on failure too


# ---------------------------------------------------------------------------- errors
def test_fos_profile_rejects_bad_shapes_and_values(tmp_path: Path) -> None:
    out = tmp_path / "f.png"
    t, fos = _t(), _fos(np.random.default_rng(1))
    with pytest.raises(ShapeError, match=r"fos has shape \(60, 3\), expected \(60, 4\)"):
        plot_fos_profile(t, fos[:, :3], 1.06, out)
    with pytest.raises(ShapeError, match=r"^t has shape \(60, 1\)"):
        plot_fos_profile(t[:, None], fos, 1.06, out)
    with pytest.raises(ShapeError, match=r"std has shape \(59, 4\)"):
        plot_fos_profile(t, fos, 1.06, out, std=fos[1:])
    with pytest.raises(ShapeError, match=r"lower has shape \(4, 60\)"):
        plot_fos_profile(t, fos, 1.06, out, lower=fos.T)
    with pytest.raises(ValidationError, match="fos = 'high' is not a numeric array"):
        plot_fos_profile(t, "high", 1.06, out)
    with pytest.raises(ValidationError, match="threshold = '1.06' must be a real number"):
        plot_fos_profile(t, fos, "1.06", out)
    with pytest.raises(ValidationError, match="threshold = nan must be finite"):
        plot_fos_profile(t, fos, float("nan"), out)
    with pytest.raises(ValidationError, match=r"threshold = -1 is outside"):
        plot_fos_profile(t, fos, -1.0, out)
    with pytest.raises(ValidationError, match=r"std\[0, 0\] = -0.1 must be >= 0"):
        plot_fos_profile(t, fos, 1.06, out, std=np.full((T, 4), -0.1))
    with pytest.raises(ValidationError, match="has no finite value"):
        plot_fos_profile(t, np.full((T, 4), np.nan), 1.06, out)
    bad = fos.copy()
    bad[3, 2] = np.inf
    with pytest.raises(ValidationError, match=r"fos\[3, 2\] = inf must be finite or NaN"):
        plot_fos_profile(t, bad, 1.06, out)
    with pytest.raises(ValidationError, match=r"t must be non-decreasing, but t\[6\]"):
        plot_fos_profile(np.r_[t[:6], 0.0, t[7:]], fos, 1.06, out)
    with pytest.raises(ValidationError, match="must name a PNG file"):
        plot_fos_profile(t, fos, 1.06, tmp_path / "f.svg")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        plot_fos_profile(t, fos, 1.06, tmp_path / "missing" / "f.png")
    assert list(tmp_path.iterdir()) == []


def test_curvature_amplitude_rejects_bad_shapes(tmp_path: Path) -> None:
    out = tmp_path / "c.png"
    theta, static, amp = _curvature()
    for name, args in (("theta", (theta[:, :2], static, amp)),
                       ("theta_static", (theta, static[:10], amp)),
                       ("amplitude", (theta, static, amp[..., None]))):
        with pytest.raises(ShapeError, match=rf"^{name} has shape"):
            plot_curvature_amplitude(_t(), *args, out)
    with pytest.raises(ValidationError, match=r"t\[0\] = nan s is not finite"):
        plot_curvature_amplitude(np.r_[np.nan, _t()[1:]], theta, static, amp, out)


def test_joint_speeds_rejects_bad_input(tmp_path: Path) -> None:
    out = tmp_path / "j.png"
    profiles = _profiles()
    t, qd = profiles["fast"]
    with pytest.raises(ShapeError, match=r"profiles\['fast'\] qd has shape \(40, 6\)"):
        plot_joint_speeds({"fast": (t, qd[:, :6])}, LIMITS, out)
    with pytest.raises(ShapeError, match=r"profiles\['fast'\] t has shape \(\)"):
        plot_joint_speeds({"fast": (1.0, qd)}, LIMITS, out)
    with pytest.raises(ShapeError, match=r"limits_rad_s has shape \(6,\), expected \(7,\)"):
        plot_joint_speeds(profiles, LIMITS[:6], out)
    with pytest.raises(ValidationError, match=r"limits_rad_s\[2\] = 0.0 rad/s"):
        plot_joint_speeds(profiles, np.where(np.arange(7) == 2, 0.0, LIMITS), out)
    with pytest.raises(ValidationError, match="non-empty dict"):
        plot_joint_speeds({}, LIMITS, out)
    with pytest.raises(ValidationError, match=r"profiles\['fast'\] must be a pair"):
        plot_joint_speeds({"fast": (t, qd, t)}, LIMITS, out)
    bad = qd.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValidationError, match=r"qd\[1, 0\] = nan rad/s must be finite"):
        plot_joint_speeds({"fast": (t, bad)}, LIMITS, out)


def test_transport_rows_are_validated(tmp_path: Path) -> None:
    out = tmp_path / "t.png"
    rows = _rows()
    with pytest.raises(ValidationError, match="non-empty list of dicts"):
        plot_transport_times([], out)
    del rows[4]["conservative_s"]
    with pytest.raises(ValidationError, match=r"rows\[4\] lacks the key\(s\) \['conservative_s'\]"):
        plot_transport_times(rows, out)
    rows = _rows()
    rows[2]["fast_s"] = -1.0
    with pytest.raises(ValidationError, match=r"rows\[2\]\['fast_s'\] = -1 s must be finite"):
        transport_time_summary(rows)
    rows = _rows()
    rows[0]["task"] = 3
    with pytest.raises(ValidationError, match=r"rows\[0\]\['task'\] = 3 must be"):
        transport_time_summary(rows)


# ---------------------------------------------------------------------------- Table V
def test_transport_time_summary_matches_hand_computed_numbers() -> None:
    rows = [
        {"task": "tau1", "package": "P11", "fast_s": 10.0, "conservative_s": None,
         "optimized_s": 15.0, "oracle_s": 14.0},
        {"task": "tau1", "package": "P12", "fast_s": 10.0, "conservative_s": 20.0,
         "optimized_s": 16.0, "oracle_s": None},
        {"task": "tau1", "package": "P13", "fast_s": 10.0, "conservative_s": 20.0,
         "optimized_s": 17.0, "oracle_s": 13.0},
        {"task": "tau2", "package": "P11", "fast_s": 8.0, "conservative_s": None,
         "optimized_s": None},
        {"task": "tau3", "package": "P11", "fast_s": None, "conservative_s": 8.0,
         "optimized_s": 10.0, "oracle_s": None},
    ]
    s = transport_time_summary(rows)
    assert list(s) == ["tau1", "tau2", "tau3"]  # first-appearance order
    # tau1: optimized mean (15 + 16 + 17) / 3 = 16; improvement (20 - 16) / 20 = 20 %,
    # the same as the mean of the per-package improvements (25, 20, 15) %.
    assert s["tau1"] == pytest.approx({
        "fast": 10.0, "conservative": 20.0, "optimized_mean": 16.0, "optimized_min": 15.0,
        "optimized_max": 17.0, "oracle_mean": 13.5, "oracle_min": 13.0, "oracle_max": 14.0,
        "improvement_percent": 20.0})
    assert s["tau2"] == {"fast": 8.0, "conservative": None, "optimized_mean": None,
                         "optimized_min": None, "optimized_max": None, "oracle_mean": None,
                         "oracle_min": None, "oracle_max": None, "improvement_percent": None}
    # tau3: slower than conservative, (8 - 10) / 8 = -25 %
    assert s["tau3"]["fast"] is None
    assert s["tau3"]["improvement_percent"] == pytest.approx(-25.0)


def test_transport_plot_annotates_the_summary(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    texts: list[str] = []
    original = matplotlib.figure.Figure.savefig

    def recording_savefig(self, *args, **kwargs):
        texts.extend(t.get_text() for ax in self.axes for t in ax.texts)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", recording_savefig)
    rows = _rows()
    plot_transport_times(rows, tmp_path / "t.png")
    # tau1: conservative 4, optimized 2.8, 3.0, 3.2 -> mean 3.0 -> 25.0 %;
    # tau3: conservative 3, optimized 2.1, 2.25 (third missing) -> 2.175 -> 27.5 %
    assert texts == ["25.0 % faster", "25.0 % faster", "27.5 % faster"]
    summary = transport_time_summary(rows)
    assert [fig_planning.improvement_label(v["improvement_percent"]) for v in summary.values()] \
        == texts
    assert fig_planning.improvement_label(-3.04) == "3.0 % slower"


def test_fos_profile_annotates_the_minimum(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    texts: list[str] = []
    original = matplotlib.figure.Figure.savefig

    def recording_savefig(self, *args, **kwargs):
        ax = self.axes[0]
        texts.extend(t.get_text() for t in ax.texts)
        texts.extend(ax.get_legend_handles_labels()[1])
        return original(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", recording_savefig)
    t = np.linspace(0.0, 1.0, 101)
    fos = np.full((101, 4), 1.5)
    fos[42, 1] = 1.083  # edge 2 at t = 0.42 s
    fos[50:55, 3] = np.nan
    plot_fos_profile(t, fos, 1.06, tmp_path / "f.png")
    assert "min 1.083 at 0.42 s, edge 2" in texts
    assert {"edge 1", "edge 2", "edge 3", "edge 4", "threshold 1.06"} <= set(texts)
