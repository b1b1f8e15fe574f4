"""A fleet plan's bus: one router, or a mesh whose routers each connect to all the others and
over which the services are spread, each knowing every router to move to."""

from __future__ import annotations

import json
from pathlib import Path

from ling_tools.launcher import FleetPlan

MESH = ("tcp/127.0.0.1:17448", "tcp/127.0.0.1:17449")


def connects(plan: FleetPlan) -> dict[str, list[str]]:
    return {
        s.name: s.environ["LING_ZENOH_CONNECT"].split(",") for s in plan.services() if not s.router
    }


def test_a_lone_router_is_every_services_bus(tmp_path: Path) -> None:
    plan = FleetPlan(var=tmp_path, zenoh="tcp/127.0.0.1:17447", insecure=True)
    assert plan.routers == ["tcp/127.0.0.1:17447"]
    assert set(map(tuple, connects(plan).values())) == {("tcp/127.0.0.1:17447",)}
    assert plan.prepare() == [] and not (tmp_path / "routers").exists()
    assert "connect" not in plan.router_config(plan.zenoh)


def test_the_services_are_spread_over_a_mesh_and_know_every_router(tmp_path: Path) -> None:
    plan = FleetPlan(var=tmp_path, zenoh="tcp/127.0.0.1:17447", insecure=True, mesh=MESH)
    services = plan.services()
    routers = [s for s in services if s.router]
    assert [s.name for s in services[: len(routers)]] == ["router-2", "router-3"]  # first up
    assert [s.module for s in routers] == ["ling.router", "ling.router"]
    lists = connects(plan)
    for connect in lists.values():
        assert sorted(connect) == sorted(plan.routers)
    firsts = [connect[0] for connect in lists.values()]
    assert set(firsts) == set(plan.routers)  # each router is some service's first
    assert (
        max(firsts.count(r) for r in plan.routers) - min(firsts.count(r) for r in plan.routers) <= 1
    )


def test_each_router_of_a_mesh_connects_to_the_others_not_itself(tmp_path: Path) -> None:
    plan = FleetPlan(var=tmp_path, zenoh="tcp/127.0.0.1:17447", insecure=True, mesh=MESH)
    plan.prepare()
    for service, endpoint in zip([s for s in plan.services() if s.router], MESH, strict=True):
        flag, path = service.args
        config = json.loads(Path(path).read_text())
        assert flag == "-c" and config == plan.router_config(endpoint)
        assert config["listen"]["endpoints"] == [endpoint]
        assert config["connect"]["endpoints"] == [r for r in plan.routers if r != endpoint]


def test_a_secure_meshs_routers_check_tls_and_access(tmp_path: Path) -> None:
    mesh = tuple(endpoint.replace("tcp/", "tls/") for endpoint in MESH)
    plan = FleetPlan(var=tmp_path, zenoh="tls/127.0.0.1:17447", robots=("kuri-1",), mesh=mesh)
    plan.prepare()
    config = json.loads(plan.router_file(mesh[0]).read_text())
    assert config["transport"]["link"]["protocols"] == ["tls"]
    assert config["access_control"]["default_permission"] == "deny"
    assert config["connect"]["endpoints"] == [plan.zenoh, mesh[1]]
