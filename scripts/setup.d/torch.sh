# shellcheck shell=bash
# Sourced by scripts/test: installs libtorch for the `torch` feature (GarNet, KCNet) and enables it.
#
# tch 0.27 builds against PyTorch 2.15.0 as PyPI ships it. The wheel and its CUDA dependency wheels
# (~5 GB) go into .venv-torch/ at the repository root (gitignored); libtorch does not load without
# the CUDA wheels even on a CPU-only machine, so they stay. The build finds libtorch through
# LIBTORCH_USE_PYTORCH=1 and the venv's python first on PATH; binaries find it at run time through
# the rpath that build.rs (root) and perception/build.rs write, so no LD_LIBRARY_PATH is needed.
#
# Idempotent: a venv that already imports torch 2.15.0 is kept as is. Set DRAPE_NO_TORCH=1 to
# skip (the workspace then builds and tests without the `torch` feature).

drape_torch_setup() {
    local root venv want
    root="$(pwd)"
    venv="$root/.venv-torch"
    want="2.15.0"
    if [ "${DRAPE_NO_TORCH:-0}" = "1" ]; then
        echo "== torch: skipped (DRAPE_NO_TORCH=1)"
        return 0
    fi
    if ! "$venv/bin/python" -c "import sys, torch, numpy, scipy; sys.exit(0 if torch.__version__.split('+')[0] == '$want' else 1)" 2>/dev/null; then
        echo "== torch: installing torch==$want, numpy, scipy into $venv (first run only, ~5 GB)"
        local python
        python="$(command -v python3.11 || command -v python3)" || {
            echo "torch.sh: no python3 found; install CPython 3.11 with pip, or set DRAPE_NO_TORCH=1" >&2
            return 1
        }
        [ -x "$venv/bin/python" ] || "$python" -m venv "$venv" || return 1
        "$venv/bin/python" -m pip install --quiet "torch==$want" numpy scipy || {
            echo "torch.sh: pip could not install torch==$want into $venv" >&2
            return 1
        }
    fi
    export LIBTORCH_USE_PYTORCH=1
    export PATH="$venv/bin:$PATH"
    FEATURES+=(torch)
    echo "== torch: $("$venv/bin/python" -c 'import torch; print(torch.__version__)') from $venv"
}

drape_torch_setup || return 1
unset -f drape_torch_setup
