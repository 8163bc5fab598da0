"""The real worker processes: same answers as the library, deterministic across workers."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from fosplan.service.app import create_app
from fosplan.service.settings import ServiceSettings


@pytest.fixture(scope="module")
def processes():
    # one process per lane: the quick lane answers unrefined plans, the other refines
    app = create_app(ServiceSettings(pool="process", workers=1))
    with TestClient(app) as c:
        yield c


def test_process_workers_answer_like_the_threads(processes, client, p15) -> None:
    for path in ("tau1", "tau2"):  # tau2 needs a refinement for P15
        body = {"observation": p15[0], "path": path}
        a = processes.post("/v1/plan", json=body).json()
        b = processes.post("/v1/plan", json=body).json()
        c = client.post("/v1/plan", json=body).json()
        assert a["trajectory"] == b["trajectory"] == c["trajectory"]
        assert a["duration_s"] == c["duration_s"]
    assert a["refined_with"]
