#!/usr/bin/env bash
# Make the Python environment of the project and build the `biped_nmpc`
# package into it:
#
#   scripts/python-env.sh            # .venv at the repository root
#   BIPED_VENV=/some/venv scripts/python-env.sh
#
# 1. creates the virtual environment with `python3 -m venv` (PYTHON names
#    another interpreter) unless it exists;
# 2. installs python/requirements.txt from PyPI (maturin, numpy, pytest,
#    mujoco, pandas; pinned);
# 3. builds crates/biped-py with maturin and installs it into the
#    environment (`maturin develop`, cargo's dev profile, which this
#    workspace optimizes at opt-level 3; MATURIN_PROFILE=release for a
#    release build).
#
# Then: .venv/bin/python -m pytest python/tests   (or `cargo xtask test`).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
venv=${BIPED_VENV:-$root/.venv}
python=${PYTHON:-python3}

if [ ! -x "$venv/bin/python" ]; then
    if ! "$python" -c 'import venv, ensurepip' >/dev/null 2>&1; then
        echo "python-env: '$python' has no venv/ensurepip module (Debian: apt-get install -y python3-venv)" >&2
        exit 1
    fi
    echo "python-env: creating $venv with $("$python" --version 2>&1)" >&2
    "$python" -m venv "$venv"
fi

# pip prints its progress only when something is installed
"$venv/bin/python" -m pip install --disable-pip-version-check -q -r python/requirements.txt

profile=${MATURIN_PROFILE:-dev}
echo "python-env: building biped_nmpc (maturin develop, profile $profile)" >&2
VIRTUAL_ENV=$venv PATH="$venv/bin:$PATH" PYO3_PYTHON="$venv/bin/python" \
    "$venv/bin/maturin" develop --quiet --profile "$profile" \
    --manifest-path crates/biped-py/Cargo.toml
"$venv/bin/python" -c 'import biped_nmpc; print("python-env: biped_nmpc", biped_nmpc.__version__, "from", biped_nmpc.__file__)' >&2
