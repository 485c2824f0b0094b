# shellcheck shell=bash
# Sourced by scripts/test: installs libtorch for the `torch` feature (GarNet, KCNet) and enables it.
#
# tch 0.27 builds against PyTorch 2.15.0 as PyPI ships it, pinned in torch-requirements.txt
# (~4.5 GB installed: libtorch links the CUDA wheels, so they stay even on a CPU-only machine).
# The venv lives once per user, in ${DRAPE_TORCH_VENV:-~/.cache/drape/venv-torch-2.15.0}, so that
# every clone on a machine (a CI clone beside a working one) shares it; .venv-torch at the
# repository root is a symlink to it, which the tests use to find PyTorch's python. The build finds
# libtorch through LIBTORCH_USE_PYTORCH=1 and the venv's python first on PATH; binaries find it at
# run time through the rpath that build.rs writes, so no LD_LIBRARY_PATH is needed.
#
# Idempotent: a venv that already imports torch 2.15.0 is kept as is. Set DRAPE_NO_TORCH=1 to
# skip (the workspace then builds and tests without the `torch` feature); with too little disk to
# install it is skipped too, with a warning, unless DRAPE_REQUIRE_TORCH=1.

drape_torch_setup() {
    local want venv link requirements python free_kb
    want="2.15.0"
    venv="${DRAPE_TORCH_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/drape/venv-torch-$want}"
    link="$(pwd)/.venv-torch"
    requirements="$(pwd)/scripts/setup.d/torch-requirements.txt"
    if [ "${DRAPE_NO_TORCH:-0}" = "1" ]; then
        echo "== torch: skipped (DRAPE_NO_TORCH=1)"
        return 0
    fi
    if ! "$venv/bin/python" -c "import sys, torch, numpy, scipy; sys.exit(0 if torch.__version__.split('+')[0] == '$want' else 1)" 2>/dev/null; then
        python="$(command -v python3.11 || command -v python3)" || {
            echo "torch.sh: no python3 found; install CPython 3.11 with pip, or set DRAPE_NO_TORCH=1" >&2
            return 1
        }
        mkdir -p "$(dirname "$venv")" || return 1
        # The wheels unpack to ~4.5 GB next to ~3 GB of downloads: say so before pip runs out.
        free_kb="$(df -Pk "$(dirname "$venv")" | awk 'NR == 2 { print $4 }')"
        if [ -n "$free_kb" ] && [ "$free_kb" -lt $((8 * 1024 * 1024)) ]; then
            echo "torch.sh: $((free_kb / 1024)) MB free under $(dirname "$venv"); PyTorch needs ~8 GB while it installs." >&2
            echo "torch.sh: free some space or point DRAPE_TORCH_VENV elsewhere." >&2
            if [ "${DRAPE_REQUIRE_TORCH:-0}" = "1" ]; then
                return 1
            fi
            # A full disk is the machine's limit, not a failing test: say so loudly and go on
            # without the networks (DRAPE_REQUIRE_TORCH=1 makes it an error instead).
            echo "== torch: SKIPPED for lack of disk space: the GarNet/KCNet (torch feature) tests do not run"
            return 0
        fi
        echo "== torch: installing torch==$want, numpy, scipy into $venv (first run only, ~4.5 GB)"
        rm -rf "$venv"
        "$python" -m venv "$venv" || return 1
        # Downloads go to a temporary folder beside the venv (not a small /tmp) and are not cached.
        mkdir -p "$venv/.pip-tmp"
        TMPDIR="$venv/.pip-tmp" "$venv/bin/python" -m pip install --quiet --no-cache-dir --no-deps \
            -r "$requirements" || {
            echo "torch.sh: pip could not install torch==$want into $venv" >&2
            rm -rf "$venv"
            return 1
        }
        rm -rf "$venv/.pip-tmp"
    fi
    if [ "$(readlink "$link" 2>/dev/null)" != "$venv" ]; then
        rm -rf "$link"
        ln -s "$venv" "$link"
    fi
    export LIBTORCH_USE_PYTORCH=1
    export PATH="$venv/bin:$PATH"
    FEATURES+=(torch)
    echo "== torch: $("$venv/bin/python" -c 'import torch; print(torch.__version__)') from $venv"
}

drape_torch_setup || return 1
unset -f drape_torch_setup
