# One image for the API and the worker (the command picks the role). Same packages as the native set-up.
FROM python:3.11-slim-bookworm
ENV PYOPENGL_PLATFORM=egl PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 TMT_CACHE_DIR=/var/cache/tmt
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libopengl0 nodejs npm \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY requirements.lock ./
RUN pip install -r requirements.lock
COPY . .
RUN pip install --no-deps -e . && npm ci --no-audit --no-fund --silent && tmt materials build
EXPOSE 8000
CMD ["tmt", "--help"]
