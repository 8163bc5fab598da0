"""Every reader refuses what is not a bounded regular file, before it allocates.

FIFOs (which block an ``open`` forever), ``/dev/zero`` (which never ends), directories
and oversized files are refused by ``os.stat`` before the file is opened; the counts
and sizes a header declares (a PLY's vertices, a PCD's points, an ``.npz`` member's
uncompressed size or ``.npy`` shape) are checked against the file before anything is
allocated or decompressed. Each test has a short timeout: a reader that blocks or
decompresses would fail it rather than stall the suite.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import struct
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from fosplan.core import io as core_io
from fosplan.core.io import (
    check_regular_file,
    parse_json,
    read_bounded_bytes,
    read_json_file,
    remove_stale_temp_dirs,
)
from fosplan.data import read_dataset, read_mocap_run, read_point_cloud
from fosplan.data.artifact import manifest_digest, read_artifact
from fosplan.data.npz import load_npz
from fosplan.data.observation import read_observation
from fosplan.errors import ArtifactError, FileFormatError
from fosplan.testbed.files import read_package_file, read_pickup

pytestmark = pytest.mark.timeout(60)

DEV_ZERO = Path("/dev/zero")
needs_posix = pytest.mark.skipif(not DEV_ZERO.exists() or not hasattr(os, "mkfifo"),
                                 reason="needs /dev/zero and FIFOs (POSIX)")


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _zero(path: Path) -> Path:
    path.symlink_to(DEV_ZERO)
    return path


# ------------------------------------------------------------------ the helpers


@needs_posix
def test_check_regular_file_names_what_it_refuses(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="is a FIFO \\(named pipe\\), not a regular "
                       "observation file"):
        check_regular_file(_fifo(tmp_path / "f"), "observation")
    with pytest.raises(FileFormatError, match="is a character device"):
        check_regular_file(DEV_ZERO)
    with pytest.raises(FileFormatError, match="is a character device"):
        read_bounded_bytes(_zero(tmp_path / "z"), 100)   # through a symlink
    with pytest.raises(FileFormatError, match="is a directory, not a package file"):
        check_regular_file(tmp_path, "package")
    with pytest.raises(FileFormatError, match="no such file"):
        check_regular_file(tmp_path / "none")
    with pytest.raises(FileFormatError, match="cannot be read"):
        check_regular_file("bad\x00name")


def test_size_caps_and_empty_files(tmp_path: Path) -> None:
    p = tmp_path / "big.json"
    p.write_bytes(b" " * 2000)
    with pytest.raises(FileFormatError, match=r"is 2000 bytes \(2000 bytes\); a package file "
                       r"may have at most 1000 bytes"):
        read_bounded_bytes(p, 1000, "package")
    assert read_bounded_bytes(p, 2000) == b" " * 2000
    (tmp_path / "e").write_bytes(b"")
    with pytest.raises(FileFormatError, match="file is empty"):
        read_bounded_bytes(tmp_path / "e", 10)
    assert read_bounded_bytes(tmp_path / "e", 10, allow_empty=True) == b""


def test_a_file_that_grows_past_the_cap_while_read_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = tmp_path / "grows"
    p.write_bytes(b"x" * 10)
    real_fdopen = os.fdopen

    def grown(fd: int, *args: object, **kwargs: object):
        with open(p, "ab") as fh:   # the file grows after the checks
            fh.write(b"y" * 100)
        return real_fdopen(fd, *args, **kwargs)

    monkeypatch.setattr(core_io.os, "fdopen", grown)
    with pytest.raises(FileFormatError, match="may have at most 50 bytes"):
        read_bounded_bytes(p, 50)


@pytest.mark.parametrize(("text", "message"), [
    ('{"mass_kg": 1e400}', "mass_kg = 1e400 is beyond the float64 range"),
    ('{"a": {"b": [1, -Infinity]}}', r"a.b\[1\] = -Infinity is not a number"),
    ('{"n": 99999999999999999999}', "n = 99999999999999999999 is an integer beyond"),
    ('{"n": ' + "9" * 5000 + "}", "is an integer beyond the int64 range"),
    ('{"k": 1, "k": 2}', "key 'k' appears twice"),
    ("[" * 33 + "]" * 33, "nested 33 levels deep; at most 32"),
    ("[" * 200000 + "]" * 200000, "nested 200000 levels deep; at most 32"),
    ('{"a": ', "invalid JSON at line 1, column 7"),
])
def test_parse_json_refuses_what_python_accepts(text: str, message: str) -> None:
    with pytest.raises(FileFormatError, match=message):
        parse_json(text, "doc.json")


def test_parse_json_keeps_valid_documents() -> None:
    doc = '{"a": [1, 2.5, -3e-5, true, null, "x"], "b": {"c": 9223372036854775807}}'
    assert parse_json(doc.encode(), "d.json") == json.loads(doc)
    with pytest.raises(FileFormatError, match="is not UTF-8 text"):
        parse_json(b'{"a": "\xff"}', "d.json")


def test_stale_temp_dirs_of_live_writers_are_kept(tmp_path: Path) -> None:
    target = tmp_path / "out"
    live = tmp_path / f".out.{os.getpid()}.abcdef012345.tmp"
    live.mkdir()
    other = tmp_path / ".other.1.abcdef012345.tmp"   # another target's
    other.mkdir()
    assert remove_stale_temp_dirs(target) == []
    assert live.exists() and other.exists()


# ------------------------------------------------------------------ every reader


def _readers(tmp: Path, pickup_dir: Path, small_artifact: Path
             ) -> dict[str, tuple[Callable[[Path], object], Callable[[Path], Path]]]:
    """reader name -> (read function, where to put the hostile file)."""
    def in_copy(src: Path, name: str) -> Callable[[Path], Path]:
        def place(_: Path) -> Path:
            dst = tmp / f"{src.name}-{name}"
            shutil.copytree(src, dst)
            (dst / name).unlink()
            return dst / name
        return place

    def run_dir(which: str) -> Callable[[Path], Path]:
        def place(_: Path) -> Path:
            (tmp / "RUN.npz").unlink(missing_ok=True)
            (tmp / "RUN.json").unlink(missing_ok=True)
            (tmp / "RUN.npz" if which == "json" else tmp / "RUN.json").write_text("{}")
            return tmp / f"RUN.{which}"
        return place

    return {
        "point cloud": (read_point_cloud, lambda _: tmp / "c.ply"),
        "observation": (read_observation, lambda _: tmp / "observation.json"),
        "package": (read_package_file, lambda _: tmp / "p.json"),
        "pickup instance": (lambda p: read_pickup(p.parent),
                            in_copy(pickup_dir, "testbed-instance.json")),
        "pickup observation": (lambda p: read_pickup(p.parent),
                               in_copy(pickup_dir, "observation.json")),
        "pickup cloud": (lambda p: read_pickup(p.parent), in_copy(pickup_dir, "cloud.ply")),
        "model manifest": (lambda p: read_artifact(p.parent, "demo-kind"),
                           in_copy(small_artifact, "model.json")),
        "model arrays": (lambda p: read_artifact(p.parent, "demo-kind"),
                         in_copy(small_artifact, "arrays.npz")),
        "mocap arrays": (read_mocap_run, run_dir("npz")),
        "mocap metadata": (lambda p: read_mocap_run(p.with_suffix(".npz")), run_dir("json")),
        "dataset header": (lambda p: read_dataset(p.parent), lambda _: tmp / "ds" / "dataset.json"),
    }


READERS = ["point cloud", "observation", "package", "pickup instance", "pickup observation",
           "pickup cloud", "model manifest", "model arrays", "mocap arrays", "mocap metadata",
           "dataset header"]


@needs_posix
@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "directory"])
@pytest.mark.parametrize("reader", READERS)
def test_no_reader_opens_a_fifo_a_device_or_a_directory(
        tmp_path: Path, pickup_dir: Path, small_artifact: Path, reader: str, kind: str) -> None:
    read, place = _readers(tmp_path, pickup_dir, small_artifact)[reader]
    target = place(tmp_path)
    target.parent.mkdir(parents=True, exist_ok=True)
    if kind == "fifo":
        _fifo(target)
    elif kind == "dev-zero":
        _zero(target)
    else:
        target.mkdir()
    t0 = time.perf_counter()
    # a symlink to /dev/zero as the cloud resolves out of its folder: refused as well
    with pytest.raises(FileFormatError, match="FIFO|character device|directory|outside the "
                       "folder"):
        read(target)
    assert time.perf_counter() - t0 < 5.0


# ------------------------------------------------------------------ declared counts


def test_a_ply_declaring_4e9_vertices_is_refused_before_allocation(tmp_path: Path) -> None:
    p = tmp_path / "c.ply"
    for fmt in ("ascii", "binary_little_endian"):
        p.write_text(f"ply\nformat {fmt} 1.0\nelement vertex 4000000000\nproperty float x\n"
                     "property float y\nproperty float z\nend_header\n0 0 0\n")
        with pytest.raises(FileFormatError, match="declares 4000000000 vertex rows; a point "
                           "cloud may have at most 4194304"):
            read_point_cloud(p)
    p.write_text("ply\nformat ascii 1.0\nelement vertex 1000000\nproperty float x\n"
                 "property float y\nproperty float z\nend_header\n0 0 0\n")
    with pytest.raises(FileFormatError, match=r"truncated PLY: the header declares 1000000 "
                       r"vertex rows \(at least 5999999 bytes of ascii data\) but only 6"):
        read_point_cloud(p)
    p.write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                 "property float z\nelement face 3000000\nproperty list uchar int v\n"
                 "end_header\n0 0 0\n")
    with pytest.raises(FileFormatError, match="3000000 face rows"):
        read_point_cloud(p)
    p.write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n")
    with pytest.raises(FileFormatError, match="malformed PLY header, line 4"):
        read_point_cloud(p)


def _pcd(points: int, data: str, *, extra_count: int = 0) -> bytes:
    fields, size, kind, count = "x y z", "4 4 4", "F F F", "1 1 1"
    if extra_count:
        fields, size, kind, count = (f"{fields} n", f"{size} 4", f"{kind} F",
                                     f"{count} {extra_count}")
    return (f"VERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {kind}\nCOUNT {count}\n"
            f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\n"
            f"DATA {data}\n").encode()


@pytest.mark.parametrize(("content", "message"), [
    (_pcd(10**9, "ascii") + b"1 2 3\n", "POINTS 1000000000; a point cloud may have at most"),
    (_pcd(1000, "ascii") + b"1 2 3\n", r"POINTS 1000 \(at least 5999 bytes of ascii data\)"),
    (_pcd(2, "binary") + b"\0" * 8, "truncated binary data"),
    (_pcd(2, "ascii", extra_count=100000) + b"1 2 3\n", "takes 400012 bytes; at most 4096"),
    (_pcd(4, "binary_compressed") + struct.pack("<II", 10, 4_000_000_000) + b"\0" * 10,
     "declares 10 compressed and 4000000000 uncompressed bytes"),
    (_pcd(4, "binary_compressed") + struct.pack("<II", 10**6, 48) + b"\0" * 10,
     "declares 1000000 compressed"),
])
def test_a_pcd_declaring_more_than_it_holds_is_refused(tmp_path: Path, content: bytes,
                                                        message: str) -> None:
    p = tmp_path / "c.pcd"
    p.write_bytes(content)
    with pytest.raises(FileFormatError, match=message):
        read_point_cloud(p)


def _npz(members: dict[str, bytes], *, compression: int = zipfile.ZIP_STORED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as z:
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _header(descr: str, shape: tuple[int, ...]) -> bytes:
    """A version 1.0 ``.npy`` header declaring ``shape`` of ``descr``."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False,
                                               "shape": shape})
    return buf.getvalue()


def _bomb(n_bytes: int) -> bytes:
    """An archive with one deflated member of ``n_bytes`` zeros (about n / 1000 bytes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z, \
            z.open("bomb.npy", "w", force_zip64=True) as fh:
        fh.write(_header("|u1", (n_bytes,)))
        block = bytes(1 << 20)
        for _ in range(n_bytes >> 20):
            fh.write(block)
    return buf.getvalue()


def test_an_npz_bomb_is_refused_before_decompression(monkeypatch: pytest.MonkeyPatch) -> None:
    data = _bomb(300 << 20)
    assert len(data) < 1 << 20
    opened = []
    real = zipfile.ZipFile.open
    monkeypatch.setattr(zipfile.ZipFile, "open",
                        lambda self, *a, **k: opened.append(a) or real(self, *a, **k))
    with pytest.raises(FileFormatError, match="members declare 300 MiB or more uncompressed; "
                       "an .npz archive may expand to at most 256 MiB"):
        load_npz(data, "arrays.npz")
    assert opened == []   # not a byte decompressed


@pytest.mark.parametrize(("members", "message"), [
    ({"a.npy": _npy(np.zeros(3)), "dir/b.npy": _npy(np.zeros(3))},
     "member 'dir/b.npy' is not an array"),
    ({"a.txt": b"hello"}, "member 'a.txt' is not an array"),
    ({"obj.npy": _header("|O", (2,)) + b"\0" * 16},
     "array 'obj' cannot be read .*Python objects"),
    ({"big.npy": _header("<f8", (10**12,)) + b"\0" * 8},
     r"header declares shape \(1000000000000,\) of <f8 \(8000000000000 bytes\) but the "
     r"member holds 8 bytes"),
    ({"neg.npy": _header("<f8", (2,))[:-20] + b"\n"}, "array 'neg' cannot be read"),
])
def test_npz_members_and_headers_are_checked(members: dict, message: str) -> None:
    with pytest.raises(FileFormatError, match=message):
        load_npz(_npz(members), "x.npz")


def test_npz_duplicates_counts_and_required_names() -> None:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z, pytest.warns(UserWarning, match="Duplicate name"):
        z.writestr("a.npy", _npy(np.zeros(2)))
        z.writestr("a.npy", _npy(np.ones(2)))
    with pytest.raises(FileFormatError, match="member 'a.npy' appears twice"):
        load_npz(buf.getvalue(), "x.npz")
    many = _npz({f"m{i}.npy": _npy(np.zeros(1)) for i in range(300)})
    with pytest.raises(FileFormatError, match="declares 300 members; an .npz archive may "
                       "have at most 256"):
        load_npz(many, "x.npz")
    with pytest.raises(FileFormatError, match="lacks arrays 'b', 'c'"):
        load_npz(_npz({"a.npy": _npy(np.zeros(1))}), "x.npz", required=("a", "b", "c"))
    got = load_npz(_npz({"a.npy": _npy(np.arange(4)), "b.npy": b"never read"}), "x.npz",
                   load=("a",))
    np.testing.assert_array_equal(got["a"], np.arange(4))


def test_an_artifact_bomb_with_matching_digests_is_still_refused(small_artifact: Path,
                                                                 tmp_path: Path) -> None:
    import hashlib

    art = tmp_path / "art"
    shutil.copytree(small_artifact, art)
    payload = _bomb(300 << 20)
    (art / "arrays.npz").write_bytes(payload)
    manifest = json.loads((art / "model.json").read_text())
    manifest["arrays_sha256"] = hashlib.sha256(payload).hexdigest()
    manifest["sha256"] = manifest_digest(manifest)
    (art / "model.json").write_text(json.dumps(manifest))
    t0 = time.perf_counter()
    with pytest.raises(ArtifactError, match="arrays.npz: members declare 300 MiB"):
        read_artifact(art, "demo-kind")
    assert time.perf_counter() - t0 < 2.0


def test_oversized_json_inputs_are_refused(tmp_path: Path) -> None:
    p = tmp_path / "p.json"
    p.write_text('{"name": "' + "x" * (2 << 20) + '"}')
    with pytest.raises(FileFormatError, match="a package file may have at most 1 MiB"):
        read_package_file(p)
    with pytest.raises(FileFormatError, match="at most 1 MiB"):
        read_json_file(p)
