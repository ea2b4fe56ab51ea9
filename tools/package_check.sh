#!/usr/bin/env bash
# make package-check: do the published crates build from their own packages?
#
# 1. `cargo package` d3fields-core, d3fields-mppi and sim-rapier together:
#    cargo resolves mppi's and sim-rapier's dependency on d3fields-core (not
#    on crates.io) against the freshly packaged core, and verifies each
#    package by building it from its unpacked .crate.
# 2. Each package must ship the license texts and stay under MAX_CRATE_KIB
#    compressed; the file lists are printed.
# 3. A scratch crate outside the workspace depends on the unpacked packages
#    by path (core through [patch.crates-io], as a registry would resolve
#    it) and runs one doctest example of each (tools/package_check/main.rs).
#
# Stale packages: the verification builds take the packaged crates from a
# temporary registry, which cargo unpacks under $CARGO_HOME/registry/src/
# only if a copy of that name and version is not there already, and whose
# builds it never redoes. After an earlier run on this machine (same clone
# path), a change to core's API that mppi or sim-rapier uses would then fail
# here ("no method named ..."), against the earlier run's core. So the
# unpacked copies of our packages are removed first (crates.io's own are not
# touched) and, if there were any, our crates' builds are cleaned.
set -euo pipefail

CARGO=${CARGO:-cargo}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
TARGET=${CARGO_TARGET_DIR:-$ROOT/target}
MAX_CRATE_KIB=${MAX_CRATE_KIB:-512}
VERSION=0.1.0
CRATES=(d3fields-core d3fields-mppi sim-rapier)

cd "$ROOT"
stale=0
for c in "${CRATES[@]}"; do
    for d in "${CARGO_HOME:-$HOME/.cargo}"/registry/src/*/"$c-$VERSION"; do
        case "$d" in */index.crates.io-*) continue ;; esac
        if [ -d "$d" ]; then
            rm -rf "$d"
            stale=1
        fi
    done
done
if (( stale )); then
    echo "package-check: removed stale unpacked packages of an earlier run; cleaning their builds"
    "$CARGO" clean $(printf -- '-p %s ' "${CRATES[@]}")
fi
# --allow-dirty: the check is of what the working tree would publish. The
# verification builds take the workspace's dev profile (Cargo.toml) through
# --config, so they reuse the test build's dependencies instead of building
# them all again unoptimised.
"$CARGO" package --allow-dirty $(printf -- '-p %s ' "${CRATES[@]}") \
    --config 'profile.dev.opt-level=1' --config 'profile.dev.package."*".opt-level=2' 

SCRATCH=$TARGET/package-check
rm -rf "$SCRATCH"
mkdir -p "$SCRATCH/unpacked" "$SCRATCH/src"
for c in "${CRATES[@]}"; do
    crate=$TARGET/package/$c-$VERSION.crate
    kib=$(( ($(stat -c %s "$crate") + 1023) / 1024 ))
    files=$(tar -tzf "$crate" | sed "s|^$c-$VERSION/||")
    echo "$c: $kib KiB compressed, $(echo "$files" | wc -l) files: $(echo "$files" | tr '\n' ' ')"
    for f in LICENSE-MIT LICENSE-APACHE NOTICE README.md; do
        echo "$files" | grep -qx "$f" || { echo "package-check: $c's package lacks $f" >&2; exit 1; }
    done
    if (( kib > MAX_CRATE_KIB )); then
        echo "package-check: $c's package is $kib KiB, over the $MAX_CRATE_KIB KiB budget" >&2
        exit 1
    fi
    tar -xzf "$crate" -C "$SCRATCH/unpacked"
done

cp tools/package_check/main.rs "$SCRATCH/src/main.rs"
# The workspace's lock file pins the same dependency versions (cargo drops
# what the scratch crate does not use), so no new resolution is needed.
cp Cargo.lock "$SCRATCH/Cargo.lock"
cat > "$SCRATCH/Cargo.toml" <<TOML
[package]
name = "package-check"
version = "0.0.0"
edition = "2024"
publish = false

[dependencies]
d3fields-core = "$VERSION"
d3fields-mppi = { path = "unpacked/d3fields-mppi-$VERSION" }
sim-rapier = { path = "unpacked/sim-rapier-$VERSION" }
nalgebra = "0.35"

# What a registry would give: the packaged core, for this crate and for the
# packaged mppi and sim-rapier alike.
[patch.crates-io]
d3fields-core = { path = "unpacked/d3fields-core-$VERSION" }

# Not a member of the d3fields workspace above it.
[workspace]

[profile.dev.package."*"]
opt-level = 2
TOML
"$CARGO" run --manifest-path "$SCRATCH/Cargo.toml" --target-dir "$TARGET"
echo "package-check: the packaged crates build and run outside the workspace"
