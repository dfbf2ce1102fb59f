#!/usr/bin/env bash
# Installs MuJoCo 3.17.0 for the `mujoco` feature: the C library from the PyPI wheel
# `mujoco==3.17.0` (the only download; no Python package is installed) into vendor/mujoco/,
# which git ignores. After it, `cargo test --features mujoco` and
# `cargo run --release --features mujoco -- run scenes/push_mujoco.ron --out out` need no
# environment variable: .cargo/config.toml points mujoco-rs at vendor/mujoco/lib, and the
# crate's build script puts that folder in the programs' rpath.
set -euo pipefail
cd "$(dirname "$0")/.."
version=3.17.0
lib=vendor/mujoco/lib
if [ -f "$lib/libmujoco.so.$version" ]; then
    echo "MuJoCo $version is already installed in $lib"
    exit 0
fi
python=$(command -v python3 || command -v python || true)
[ -n "$python" ] || { echo "install-mujoco: needs python3 with pip (to fetch the mujoco==$version wheel)" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$python" -m pip download --quiet --no-deps --only-binary=:all: "mujoco==$version" -d "$tmp" >&2
wheel=$(ls "$tmp"/mujoco-"$version"-*.whl | head -n 1)
"$python" - "$wheel" "$tmp/x" <<'PY'
import sys, zipfile
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name.startswith("mujoco/libmujoco.so.") or name.startswith("mujoco/include/mujoco/"):
            z.extract(name, dest)
PY
mkdir -p "$lib" vendor/mujoco/include
cp "$tmp/x/mujoco/libmujoco.so.$version" "$lib/libmujoco.so.$version.part"
mv "$lib/libmujoco.so.$version.part" "$lib/libmujoco.so.$version"
cp -r "$tmp/x/mujoco/include/mujoco" vendor/mujoco/include/
echo "MuJoCo $version installed in $lib"
