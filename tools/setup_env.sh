#!/usr/bin/env bash
# Create .venv beside the repository and install the project with its test, campaign (the
# campaign test runs a dask LocalCluster) and interop extras.
# MAVProxy is installed without its dependencies: headless use needs only pymavlink and pyserial,
# while its full dependency set pulls GUI toolkits (about 1.3 GB).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[test,campaign]' pyserial 'mavsdk-grpc>=3'
.venv/bin/python -m pip install --quiet --no-deps 'mavproxy>=1.8.70'
