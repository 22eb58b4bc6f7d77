#!/usr/bin/env bash
# CPU-only PyTorch + timm + torchvision + safetensors environment for xtask/reference, from PyPI alone
# (PyPI has no CPU-only torch wheel, so torch is installed without its CUDA meta-dependencies and only
# the CUDA runtime libraries that torch's .so files need at import time are added; no GPU is needed).
#
# Usage: bash xtask/reference/setup-torch.sh [VENV_DIR]     (default: <repo root>/.venv-ref)
# About 3-5 minutes and 4.4 GB.  Self-contained: nothing outside this repository is used.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
VENV="${1:-$ROOT/.venv-ref}"
python3 -m venv "$VENV"
"$VENV/bin/pip" install -q --upgrade pip
# 1) torch/torchvision/timm without their declared deps (skips triton, cuda-bindings, the
#    cuda-toolkit meta package, nvidia-cusolver, nvidia-nvtx: not needed for `import torch` on CPU)
"$VENV/bin/pip" install --no-deps torch==2.15.0 torchvision==0.29.2 timm==1.0.31
# 2) the CUDA runtime libs that torch's .so files DT_NEED at import time (no GPU needed)
"$VENV/bin/pip" install --no-deps \
  nvidia-cuda-runtime==13.2.86 nvidia-cuda-cupti==13.2.86 nvidia-cuda-nvrtc==13.2.86 \
  nvidia-cublas==13.4.1.3 nvidia-cudnn-cu13==9.26.0.51 nvidia-cufft==12.2.0.57 \
  nvidia-nvjitlink==13.5.79 nvidia-cufile==1.17.1.22 nvidia-cusparse==12.7.10.12 \
  nvidia-cusparselt-cu13==0.8.1 nvidia-nccl-cu13==2.30.7 nvidia-nvshmem-cu13==3.7.2 \
  nvidia-cuda-cccl==13.3.5.0.6
# 3) pure-python / CPU deps of torch, torchvision, timm, plus safetensors and the ONNX tools
"$VENV/bin/pip" install filelock 'typing-extensions>=4.13.0' 'setuptools>=77.0.3' 'sympy>=1.13.3' \
  'networkx>=2.5.1' jinja2 'fsspec>=0.8.5' numpy pillow pyyaml huggingface_hub safetensors \
  onnx onnxruntime onnxscript
"$VENV/bin/python" -c "import torch, torchvision, timm, safetensors; print('torch', torch.__version__, '| torchvision', torchvision.__version__, '| timm', timm.__version__, '| safetensors', safetensors.__version__, '| cuda available:', torch.cuda.is_available())"
