"""The deployment files, checked without containers: they parse, name images the compose file builds or
pins, and their command lines are valid for ``millsim`` (parsed with ``services.cli.build_parser()``) and
for ``dask`` (parsed with its own click commands)."""

import importlib.metadata
import json
import re
import shlex
from pathlib import Path

import pytest
import yaml
from distributed.cli import dask_scheduler, dask_worker

from services.cli import build_parser
from services.runtime import SHUTDOWN_BUDGET_S
from tests.conftest import ROOT

DEPLOY = ROOT / "deploy"


def millsim_args(argv: list[str]):
    """Parse a ``millsim ...`` command line as the CLI would (SystemExit on a flag it does not know)."""
    return build_parser().parse_args(argv)


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = re.sub(r"\\\n", " ", (DEPLOY / "Dockerfile").read_text())
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    return [(ln.split(None, 1)[0].upper(), ln.split(None, 1)[1]) for ln in lines]


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((DEPLOY / "docker-compose.yml").read_text())


@pytest.fixture(scope="module")
def k8s() -> list[dict]:
    return list(yaml.safe_load_all((DEPLOY / "k8s" / "millsim-regress.yaml").read_text()))


def unit(name: str) -> dict[str, list[tuple[str, str]]]:
    """A systemd unit as {section: [(key, value), ...]} (keys may repeat, as Environment= does)."""
    sections, current = {}, None
    for raw in (DEPLOY / "systemd" / name).read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), [])
        else:
            key, value = line.split("=", 1)
            current.append((key.strip(), value.strip()))
    return sections


def one(section: list[tuple[str, str]], key: str) -> str:
    values = [v for k, v in section if k == key]
    assert len(values) == 1, (key, values)
    return values[0]


def millsim_image(compose) -> str:
    built = {s["image"] for s in compose["services"].values() if "build" in s}
    assert len(built) == 1, built
    return built.pop()


# --- Dockerfile ---------------------------------------------------------------------------------------


def test_dockerfile_is_slim_runs_as_non_root_and_starts_millsim():
    ins = dockerfile_instructions()
    froms = [v for k, v in ins if k == "FROM"]
    assert froms and all(re.search(r"-slim\b", f) for f in froms)
    users = [v for k, v in ins if k == "USER"]
    assert users and users[-1].split(":")[0] not in ("root", "0")
    assert [k for k, _ in ins].index("USER") > max(i for i, (k, _) in enumerate(ins) if k == "RUN")
    assert json.loads(dict(ins)["ENTRYPOINT"]) == ["millsim"]
    args = millsim_args(json.loads(dict(ins)["CMD"]))
    assert args.command == "serve" and args.host == "0.0.0.0"


def test_dockerfile_copies_what_exists_and_the_ignore_file_lets_it_through():
    readme = "README.md"  # pyproject's readme, which pip needs: the README is part of the repository
    sources = [s for k, v in dockerfile_instructions() if k == "COPY" for s in v.split()[:-1]]
    assert {"millsim", "services", "schedules", "pyproject.toml"} <= set(sources)
    for src in sources:
        assert (ROOT / src).exists() or src == readme, src
    ignore = (DEPLOY / "Dockerfile.dockerignore").read_text().splitlines()
    assert "**" in ignore
    for src in sources:
        assert f"!{src}" in ignore or f"!{src}/**" in ignore, src


# --- docker compose -----------------------------------------------------------------------------------


def test_compose_has_the_service_the_router_a_scheduler_and_two_workers(compose):
    services = compose["services"]
    image = millsim_image(compose)
    for name, service in services.items():
        assert service["image"] == image or service["image"].startswith("eclipse/zenoh:"), name
        if "build" in service:
            assert (ROOT / "deploy" / service["build"]["context"] / service["build"]["dockerfile"]).is_file()
    workers = [s for s in services.values() if s.get("entrypoint") == ["dask"] and s["command"][0] == "worker"]
    schedulers = [s for s in services.values() if s.get("entrypoint") == ["dask"] and s["command"][0] == "scheduler"]
    assert len(workers) == 2 and len(schedulers) == 1
    for name, service in services.items():
        for dep in service.get("depends_on", []):
            assert dep in services, (name, dep)


def test_zenoh_router_matches_the_python_binding(compose):
    router = compose["services"]["zenoh"]
    assert router["image"] == f"eclipse/zenoh:{importlib.metadata.version('eclipse-zenoh')}"
    assert router["command"][router["command"].index("--listen") + 1] == "tcp/0.0.0.0:7447"


def test_compose_service_is_a_zenoh_client_of_the_router(compose):
    service = compose["services"]["millsim"]
    args = millsim_args(service["command"])
    assert args.command == "serve" and args.host == "0.0.0.0"
    assert args.zenoh_connect == ["tcp/zenoh:7447"] and "zenoh" in compose["services"]
    assert service["environment"]["MILLSIM_ZENOH_MODE"] == "client"
    assert args.archive_dir in {v.split(":")[1] for v in service["volumes"]}
    assert all(p.startswith("127.0.0.1:") for p in service["ports"])


def test_compose_dask_commands_are_valid_and_point_at_the_scheduler(compose):
    services = compose["services"]
    scheduler_name, scheduler = next((n, s) for n, s in services.items() if s.get("command", [None])[0] == "scheduler")
    port = dask_scheduler.main.make_context("dask scheduler", list(scheduler["command"][1:])).params["port"]
    address = f"tcp://{scheduler_name}:{port}"
    for name, s in services.items():
        if s.get("entrypoint") == ["dask"] and s["command"][0] == "worker":
            params = dask_worker.main.make_context("dask worker", list(s["command"][1:])).params
            assert params["scheduler"] == address and params["nthreads"] == 1 and not params["preload_argv"], name
    regress = millsim_args(services["regress"]["command"])
    assert regress.command == "regress" and regress.dask == address
    assert regress.report.startswith(services["regress"]["volumes"][0].split(":")[1] + "/")
    assert f"127.0.0.1:{port}:{port}" in scheduler["ports"]


# --- systemd --------------------------------------------------------------------------------------------


def test_systemd_timer_runs_the_service_nightly():
    timer = unit("millsim-regress.timer")
    assert re.fullmatch(r"\*-\*-\* \d\d:\d\d:\d\d", one(timer["Timer"], "OnCalendar"))
    assert one(timer["Timer"], "Persistent") in ("yes", "true")
    assert (DEPLOY / "systemd" / one(timer["Timer"], "Unit")).is_file()
    assert one(timer["Install"], "WantedBy") == "timers.target"


def test_systemd_service_runs_millsim_regress_against_the_compose_scheduler(compose):
    service = unit("millsim-regress.service")["Service"]
    assert one(service, "Type") == "oneshot"
    assert one(service, "DynamicUser") == "yes" or one(service, "User") not in ("root", "0")
    argv = shlex.split(one(service, "ExecStart"))
    assert Path(argv[0]).name == "millsim"
    args = millsim_args(argv[1:])
    assert args.command == "regress" and args.dask == "tcp://127.0.0.1:8786"
    assert "127.0.0.1:8786:8786" in compose["services"]["dask-scheduler"]["ports"]
    assert args.report.startswith(f"/var/lib/{one(service, 'StateDirectory')}/")


# --- Kubernetes -----------------------------------------------------------------------------------------


def _pod_specs(docs):
    for d in docs:
        if d["kind"] == "Deployment":
            yield d["metadata"]["name"], d["spec"]["template"]["spec"]
        elif d["kind"] == "CronJob":
            yield d["metadata"]["name"], d["spec"]["jobTemplate"]["spec"]["template"]["spec"]


def test_k8s_cronjob_runs_millsim_regress_and_keeps_its_reports(k8s):
    cron = next(d for d in k8s if d["kind"] == "CronJob")
    assert cron["apiVersion"] == "batch/v1" and len(cron["spec"]["schedule"].split()) == 5
    assert cron["spec"]["concurrencyPolicy"] == "Forbid"
    pod = cron["spec"]["jobTemplate"]["spec"]["template"]["spec"]
    container = pod["containers"][0]
    assert container["command"][0] == "millsim"
    args = millsim_args(container["command"][1:])
    assert args.command == "regress"
    host, port = re.fullmatch(r"tcp://([a-z0-9-]+):(\d+)", args.dask).groups()
    service = next(d for d in k8s if d["kind"] == "Service" and d["metadata"]["name"] == host)
    assert int(port) in {p["port"] for p in service["spec"]["ports"]}
    claims = {d["metadata"]["name"] for d in k8s if d["kind"] == "PersistentVolumeClaim"}
    volumes = {v["name"]: v for v in pod["volumes"]}
    report_mount = next(m for m in container["volumeMounts"] if args.report.startswith(m["mountPath"] + "/"))
    assert volumes[report_mount["name"]]["persistentVolumeClaim"]["claimName"] in claims


def test_k8s_pods_use_the_compose_image_as_non_root_with_valid_dask_commands(k8s, compose):
    image = millsim_image(compose)
    for name, pod in _pod_specs(k8s):
        assert pod["securityContext"]["runAsNonRoot"] is True and pod["securityContext"]["runAsUser"] != 0, name
        for c in pod["containers"]:
            assert c["image"] == image, name
            if c["command"][:2] == ["dask", "worker"]:
                params = dask_worker.main.make_context("dask worker", c["command"][2:]).params
                assert params["scheduler"] == "tcp://dask-scheduler:8786" and not params["preload_argv"]
            elif c["command"][:2] == ["dask", "scheduler"]:
                assert dask_scheduler.main.make_context("dask scheduler", c["command"][2:]).params["port"] == "8786"
    workers = next(d for d in k8s if d["kind"] == "Deployment" and d["metadata"]["name"] == "dask-worker")
    assert workers["spec"]["replicas"] >= 2


# --- the live mill's probes ------------------------------------------------------------------------------


def _app_paths() -> set[str]:
    from services.api.app import create_app
    from services.settings import Settings

    return set(create_app(Settings(port=0)).openapi()["paths"])  # the documented GET routes, probes included


def test_compose_healthcheck_asks_the_readiness_endpoint(compose):
    check = " ".join(compose["services"]["millsim"]["healthcheck"]["test"])
    path = re.search(r"http://127\.0\.0\.1:8000(/[a-z]+)", check).group(1)
    assert path == "/ready" and path in _app_paths()
    args = millsim_args(compose["services"]["millsim"]["command"])
    mounts = {v.split(":")[1] for v in compose["services"]["millsim"]["volumes"]}
    assert args.reports_dir in mounts and args.port == 8000


def test_k8s_serve_deployment_probes_health_and_ready_on_the_served_port():
    docs = list(yaml.safe_load_all((DEPLOY / "k8s" / "millsim-serve.yaml").read_text()))
    deployment = next(d for d in docs if d["kind"] == "Deployment")
    container = deployment["spec"]["template"]["spec"]["containers"][0]
    args = millsim_args(container["command"][1:])
    assert container["command"][0] == "millsim" and args.command == "serve"
    ports = {p["name"]: p["containerPort"] for p in container["ports"]}
    assert ports["http"] == args.port
    probes = {kind: container[kind]["httpGet"] for kind in ("startupProbe", "livenessProbe", "readinessProbe")}
    assert probes["livenessProbe"]["path"] == "/health" and probes["readinessProbe"]["path"] == "/ready"
    assert {p["path"] for p in probes.values()} <= _app_paths()
    assert all(p["port"] == "http" for p in probes.values())
    startup = container["startupProbe"]
    assert startup["periodSeconds"] * startup["failureThreshold"] >= 180  # a first start compiles and designs
    mounts = {m["mountPath"] for m in container["volumeMounts"]}
    assert {args.archive_dir, args.reports_dir} <= mounts
    assert deployment["spec"]["template"]["spec"]["securityContext"]["runAsNonRoot"] is True


def _seconds(text: str) -> float:
    number, unit = re.fullmatch(r"(\d+(?:\.\d+)?)\s*(ms|s|min|m)?", str(text).strip()).groups()
    return float(number) * {"ms": 1e-3, "s": 1.0, None: 1.0, "min": 60.0, "m": 60.0}[unit]


def test_every_deployment_stops_with_sigterm_and_waits_longer_than_a_clean_stop_takes(compose, k8s):
    """docker stop, Kubernetes and systemd send SIGTERM, then SIGKILL after a grace period: it must cover
    ``Runtime.close`` (archives finished, children stopped), twice over for a loaded machine."""
    budget = 2 * SHUTDOWN_BUDGET_S
    service = compose["services"]["millsim"]
    assert service["stop_signal"] == "SIGTERM" and _seconds(service["stop_grace_period"]) >= budget
    cron = next(d for d in k8s if d["kind"] == "CronJob")
    assert cron["spec"]["jobTemplate"]["spec"]["template"]["spec"]["terminationGracePeriodSeconds"] >= budget
    serve = yaml.safe_load_all((DEPLOY / "k8s" / "millsim-serve.yaml").read_text())
    deployment = next(d for d in serve if d["kind"] == "Deployment")
    assert deployment["spec"]["template"]["spec"]["terminationGracePeriodSeconds"] >= budget
    section = unit("millsim-regress.service")["Service"]
    assert one(section, "KillSignal") == "SIGTERM" and one(section, "KillMode") == "mixed"
    assert _seconds(one(section, "TimeoutStopSec")) >= budget
