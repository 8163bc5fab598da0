# fosplan planning service: `docker build -t fosplan .` then
#   docker run -p 8750:8750 -e FOSPLAN_TOKEN=$(openssl rand -hex 32) fosplan
# The service binds 0.0.0.0 inside the container, so it refuses to start without
# FOSPLAN_TOKEN (docs/service.md, "Authentication").
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    OMP_NUM_THREADS=1

RUN useradd --create-home --uid 10001 fosplan
WORKDIR /opt/fosplan
COPY pyproject.toml README.md ./
COPY src ./src
RUN pip install ".[service]" && rm -rf /opt/fosplan/src

USER fosplan
WORKDIR /home/fosplan
EXPOSE 8750
CMD ["fosplan", "serve", "--host", "0.0.0.0"]
