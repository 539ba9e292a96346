# A farm on one host (or a swarm): a router, the server with its run directory on a volume,
# and workers you scale.  From the repository root:
#   docker compose -f deploy/compose/compose.yaml up -d --scale worker=4
#   docker compose -f deploy/compose/compose.yaml run --rm dashboard
name: evofarm

x-image: &image
  image: evofarm:latest
  build:
    context: ../..
    dockerfile: deploy/container/Containerfile

services:
  router:
    <<: *image
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "7447:7447"
    restart: unless-stopped

  server:
    <<: *image
    # A new run on the first start; the same command resumes it after any restart.
    command: ["server", "${EVOFARM_EXPERIMENT:-darwin-e16}", "--run-dir", "/runs/${EVOFARM_FARM:-lab}",
              "--farm", "${EVOFARM_FARM:-lab}", "--connect", "tcp/router:7447"]
    volumes:
      - runs:/runs
    depends_on:
      - router
    restart: unless-stopped
    stop_grace_period: 30s

  worker:
    <<: *image
    # One process per container; scale the service (--scale worker=N) to the cores you have.
    command: ["worker", "--procs", "1", "--connect", "tcp/router:7447"]
    depends_on:
      - router
    restart: unless-stopped
    stop_grace_period: 20s

  dashboard:
    <<: *image
    command: ["dashboard", "--connect", "tcp/router:7447", "--run-dir", "/runs/${EVOFARM_FARM:-lab}"]
    volumes:
      - runs:/runs:ro
    stdin_open: true
    tty: true
    profiles: ["dashboard"]
    depends_on:
      - router

volumes:
  runs:
