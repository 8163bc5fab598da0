"""Token, body-size limit, inline data only, timeouts and the settings' refusals."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from fosplan.errors import ValidationError
from fosplan.service.app import create_app
from fosplan.service.settings import ServiceSettings, is_loopback

from .conftest import TOKEN

PROTECTED = [("get", "/v1/paths"), ("get", "/v1/model"), ("get", "/v1/openapi.json"),
             ("post", "/v1/plan"), ("post", "/v1/plan/upload"), ("post", "/v1/fos")]


@pytest.mark.parametrize(("method", "route"), PROTECTED)
@pytest.mark.parametrize("header", [None, "Bearer wrong-token-0123456789", f"Basic {TOKEN}",
                                    f"Bearer {TOKEN}x"])
def test_every_protected_route_needs_the_token(client, method, route, header) -> None:
    headers = {"Authorization": header} if header is not None else {"Authorization": ""}
    r = getattr(client, method)(route, headers=headers, **({"json": {}} if method == "post"
                                                           else {}))
    assert r.status_code == 401
    assert r.json()["message"] and r.headers["www-authenticate"].startswith("Bearer")


def test_health_is_open(client) -> None:
    r = client.get("/v1/health", headers={"Authorization": ""})
    assert r.status_code == 200 and r.json()["status"] == "ok"


def test_without_a_token_configured_loopback_needs_none(cell_context) -> None:
    app = create_app(ServiceSettings(pool="thread", workers=1), context=cell_context)
    with TestClient(app) as c:
        assert c.get("/v1/paths").status_code == 200


@pytest.fixture(scope="module")
def small(cell_context):
    app = create_app(ServiceSettings(pool="thread", workers=1, max_body_bytes=4096,
                                     timeout_s=1e-6), context=cell_context)
    with TestClient(app) as c:
        yield c


def test_oversize_body_is_413_before_reading(small) -> None:
    r = small.post("/v1/plan", content=b"{" + b" " * 5000 + b"}",
                   headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert "4096 bytes" in r.json()["message"]


def test_oversize_body_without_a_length_is_413(small) -> None:
    def chunks():
        for _ in range(10):
            yield b" " * 1000

    r = small.post("/v1/plan", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413


@pytest.fixture(scope="module")
def hasty(cell_context):
    """A service whose requests time out after 1 microsecond."""
    app = create_app(ServiceSettings(pool="thread", workers=1, timeout_s=1e-6),
                     context=cell_context)
    with TestClient(app) as c:
        yield c


def test_request_over_its_timeout_is_504(hasty, p11) -> None:
    # a complete, valid request: planning it takes milliseconds, a thousand times the
    # timeout, so the deadline passes first whatever the machine's load
    r = hasty.post("/v1/plan", json={"observation": p11[0], "path": "tau1"})
    assert r.status_code == 504, r.text
    assert "timeout" in r.json()["message"]


@pytest.mark.parametrize("cloud", ["/etc/passwd", "cloud.ply", "../pickup/cloud.pcd"])
def test_a_file_path_is_refused(client, p11, cloud) -> None:
    doc = dict(p11[0], point_cloud=cloud)
    r = client.post("/v1/plan", json={"observation": doc, "path": "tau1"})
    assert r.status_code == 422
    assert "opens no file" in r.json()["message"]
    assert r.json()["field"] == "observation.point_cloud"


@pytest.mark.parametrize("key", ["depth_image", "point_cloud_sha256"])
def test_file_keys_are_refused(client, p11, key) -> None:
    doc = dict(p11[0], **{key: "depth.png" if key == "depth_image" else "0" * 64})
    r = client.post("/v1/plan", json={"observation": doc, "path": "tau1"})
    assert r.status_code == 422 and "opens no file" in r.json()["message"]


def test_upload_of_a_ply_plans_like_the_inline_cloud(client, p11, tmp_path) -> None:
    import json

    from fosplan.data.pointcloud import write_point_cloud

    doc, pts = p11
    write_point_cloud(tmp_path / "c.ply", pts)
    with open(tmp_path / "c.ply", "rb") as fh:
        r = client.post("/v1/plan/upload", files={"cloud": ("whatever/../x.ply", fh)},
                        data={"package": json.dumps(doc["package"]),
                              "mass_estimate_kg": str(doc["mass_estimate_kg"]),
                              "options": json.dumps({"path": "tau1"})})
    assert r.status_code == 200, r.text
    inline = client.post("/v1/plan", json={"observation": doc, "path": "tau1"}).json()
    assert r.json()["trajectory"] == inline["trajectory"]


def test_upload_of_another_file_type_is_refused(client, p11) -> None:
    import json

    r = client.post("/v1/plan/upload", files={"cloud": ("c.txt", b"1 2 3\n")},
                    data={"package": json.dumps(p11[0]["package"]), "mass_estimate_kg": "1.2",
                          "options": json.dumps({"path": "tau1"})})
    assert r.status_code == 422 and ".ply" in r.json()["message"]


def test_binding_beyond_loopback_needs_a_token() -> None:
    with pytest.raises(ValidationError, match="FOSPLAN_TOKEN"):
        ServiceSettings(host="0.0.0.0")
    with pytest.raises(ValidationError, match="at least 16"):
        ServiceSettings(host="0.0.0.0", token="short")
    assert ServiceSettings(host="0.0.0.0", token=TOKEN).auth_required


@pytest.mark.parametrize(("host", "loopback"), [("127.0.0.1", True), ("::1", True),
                                                ("localhost", True), ("127.3.4.5", True),
                                                ("0.0.0.0", False), ("::", False),
                                                ("192.168.1.10", False), ("example.org", False)])
def test_loopback(host, loopback) -> None:
    assert is_loopback(host) is loopback


def test_token_comparison_is_constant_time() -> None:
    import inspect

    from fosplan.service import auth

    assert "compare_digest" in inspect.getsource(auth.token_matches)
    assert auth.token_matches(TOKEN, TOKEN) and not auth.token_matches(TOKEN[:-1], TOKEN)
