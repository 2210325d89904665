# Sourced by the scripts that train or test: makes sure libtorch is there before cargo builds with
# the `train` feature. tch 0.26 needs PyTorch 2.13.0; it comes from PyPI's torch wheel, installed
# once into the machine's python3 (outside the repository, so every clone on the machine reuses it).
if ! python3 -c 'import torch, sys; sys.exit(torch.__version__.split("+")[0] != "2.13.0")' 2>/dev/null; then
    echo "sa2co: installing torch==2.13.0 for python3 (once per machine, about 5 GB)" >&2
    python3 -m pip install --quiet torch==2.13.0
fi
export LIBTORCH_USE_PYTORCH=1
