#!/usr/bin/env bash
# Makes a Python venv with the `lerobot` package (0.4.4, LeRobot dataset format v3.0) for
# the test that loads `unbolt export lerobot`'s output with lerobot itself:
#
#   tools/lerobot_venv.sh [VENV]            (default ~/.cache/unbolt/lerobot-venv)
#   UNBOLT_LEROBOT_PYTHON=VENV/bin/python cargo test --release --workspace -- lerobot
#
# lerobot 0.4.4 needs torch < 2.11, so it cannot share the project's PyTorch; PyPI's
# torch for Linux x86_64 is a CUDA build, so the venv is about 7.5 GB. Only what
# `LeRobotDataset` needs to load and iterate a dataset is installed (lerobot itself
# without its other dependencies); numpy stays below 2.3, as lerobot's own resolution
# keeps it.
set -euo pipefail
venv="${1:-${UNBOLT_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/unbolt}/lerobot-venv}"
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check \
  torch==2.10.0 torchvision==0.25.0 "datasets>=4,<5" "huggingface-hub>=0.34.2,<0.36" \
  "accelerate>=1.10,<2" "av>=15,<16" "packaging>=24.2,<26" "numpy<2.3"
"$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps lerobot==0.4.4
"$venv/bin/python" -c "from lerobot.datasets.lerobot_dataset import LeRobotDataset" 
echo "UNBOLT_LEROBOT_PYTHON=$venv/bin/python"
