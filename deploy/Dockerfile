# syntax=docker/dockerfile:1
# The millsim image: `millsim serve` by default; the same image runs the Dask scheduler and workers and
# the nightly `millsim regress`, so client, scheduler and workers always share one version of millsim and
# dask. Build from the repository root:  docker build -f deploy/Dockerfile -t millsim:0.1.0 .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MILLSIM_CACHE_DIR=/var/cache/millsim \
    NUMBA_CACHE_DIR=/var/cache/millsim/numba \
    MPLCONFIGDIR=/tmp/matplotlib

RUN useradd --system --uid 10001 --gid nogroup --home-dir /nonexistent --shell /usr/sbin/nologin millsim

WORKDIR /app
# dependencies first, in their own layer: an empty package is enough for pip to resolve them
COPY pyproject.toml README.md ./
RUN mkdir millsim services && touch millsim/__init__.py services/__init__.py \
    && pip install --no-compile . && pip uninstall --yes millsim \
    && rm -rf millsim services build millsim.egg-info
# a plain (not editable) install: services/schedules links to schedules/, and the wheel carries them as
# package data, where services/shipped.py looks for the shipped schedules, scenarios and baselines
COPY millsim ./millsim
COPY services ./services
COPY schedules ./schedules
RUN pip install --no-compile --no-deps . && rm -rf build millsim.egg-info \
    && mkdir -p /var/cache/millsim/numba /var/lib/millsim/reports /var/lib/millsim/archives \
    && chown -R millsim:nogroup /var/cache/millsim /var/lib/millsim

USER 10001:65534
EXPOSE 8000
VOLUME ["/var/cache/millsim", "/var/lib/millsim"]
ENTRYPOINT ["millsim"]
CMD ["serve", "--host", "0.0.0.0", "--archive-dir", "/var/lib/millsim/archives"]
