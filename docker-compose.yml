# The service: Redis (broker and job store, AOF on), the API and N workers sharing one artifact volume.
# `make demo` starts the same commands natively with the same settings (no Docker engine runs on our machines).
services:
  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec"]
    volumes:
      - redis-data:/data
  api:
    build: .
    command: ["tmt", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      TMT_REDIS_URL: redis://redis:6379/0
      TMT_STORAGE_DIR: /artifacts
    ports:
      - "8000:8000"
    volumes:
      - artifacts:/artifacts
    depends_on: [redis]
  worker:
    build: .
    command: ["tmt", "worker", "--concurrency", "1"]
    environment:
      TMT_REDIS_URL: redis://redis:6379/0
      TMT_STORAGE_DIR: /artifacts
    volumes:
      - artifacts:/artifacts
    depends_on: [redis]
volumes:
  redis-data:
  artifacts:
