# millsim with its Zenoh router and a Dask cluster for the nightly regression.
#   docker compose -f deploy/docker-compose.yml up -d --build
#   docker compose -f deploy/docker-compose.yml --profile nightly run --rm regress   # the nightly job, by hand
# Ports are published on the host's loopback only; put a reverse proxy (and MILLSIM_API_TOKEN) in front
# before opening them further.
name: millsim

x-millsim-image: &millsim-image
  image: millsim:0.1.0
  build:  # on every service of the image, so none of them tries to pull it; the layers are shared
    context: ..
    dockerfile: deploy/Dockerfile
  restart: unless-stopped
  environment: &millsim-env
    MILLSIM_CACHE_DIR: /var/cache/millsim
    NUMBA_CACHE_DIR: /var/cache/millsim/numba

services:
  zenoh:
    image: eclipse/zenoh:1.10.2  # the router; keep its version in step with eclipse-zenoh in pyproject.toml
    restart: unless-stopped
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports:
      - "127.0.0.1:7447:7447"

  millsim:
    <<: *millsim-image
    command: ["serve", "--host", "0.0.0.0", "--port", "8000", "--zenoh-connect", "tcp/zenoh:7447",
              "--archive-dir", "/var/lib/millsim/archives", "--reports-dir", "/var/lib/millsim/reports"]
    environment:
      <<: *millsim-env
      MILLSIM_ZENOH_MODE: client  # a client of the router (also the default when --zenoh-connect is given)
      MILLSIM_API_TOKEN: ${MILLSIM_API_TOKEN:-}  # set it: without a token anyone reaching port 8000 steers the mill
    depends_on: [zenoh]
    # docker stop sends SIGTERM, then SIGKILL after the grace period: millsim finishes the live coil's archive,
    # stops its design and run processes and closes the bus within services.runtime.SHUTDOWN_BUDGET_S (20 s)
    stop_signal: SIGTERM
    stop_grace_period: 60s
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - archives:/var/lib/millsim/archives
      - reports:/var/lib/millsim/reports:ro  # the nightly's reports, for GET /reports/latest
      - synthesis-cache:/var/cache/millsim
    healthcheck:  # GET /ready: 200 while a designed coil rolls, 503 before the first coil and after a stop
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/ready', timeout=5)"]
      interval: 30s
      timeout: 10s
      start_period: 120s  # the first start compiles the kernels and synthesises the controllers

  dask-scheduler:
    <<: *millsim-image
    entrypoint: ["dask"]
    command: ["scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    ports:
      - "127.0.0.1:8786:8786"  # the systemd timer's `millsim regress --dask tcp://127.0.0.1:8786`

  dask-worker-1:
    <<: *millsim-image
    entrypoint: ["dask"]
    command: ["worker", "tcp://dask-scheduler:8786", "--name", "worker-1", "--nworkers", "1", "--nthreads", "1",
              "--no-dashboard"]
    depends_on: [dask-scheduler]
    volumes:
      - synthesis-cache:/var/cache/millsim  # shared, so a controller is designed once for both workers

  dask-worker-2:
    <<: *millsim-image
    entrypoint: ["dask"]
    command: ["worker", "tcp://dask-scheduler:8786", "--name", "worker-2", "--nworkers", "1", "--nthreads", "1",
              "--no-dashboard"]
    depends_on: [dask-scheduler]
    volumes:
      - synthesis-cache:/var/cache/millsim

  regress:
    <<: *millsim-image
    profiles: ["nightly"]
    restart: "no"
    command: ["regress", "--dask", "tcp://dask-scheduler:8786", "--report", "/var/lib/millsim/reports/{date}"]
    depends_on: [dask-worker-1, dask-worker-2]
    volumes:
      - reports:/var/lib/millsim/reports

volumes:
  archives:
  reports:
  synthesis-cache:
