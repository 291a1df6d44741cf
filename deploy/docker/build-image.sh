#!/usr/bin/env bash
# Build gnpn:latest (GNPN_IMAGE overrides) from the repository's Dockerfile.
#
# GNPN_DOCKER_BUILD=auto (default): a normal build (`docker build .`: python:3.11-slim, PyTorch's
# CPU index, PyPI) when the base image can be pulled, else the offline build:
#   1. base image gnpn-base:bookworm, made once with debootstrap from the Debian mirror that
#      apt is configured with (skipped when the image exists);
#   2. a wheelhouse of exactly the locked runtime and build sets (requirements/runtime.txt and
#      build.txt), `pip download`ed on this host with its pip configuration (skipped when it
#      is complete for the current lock);
#   3. docker build --build-arg BASE_IMAGE=gnpn-base:bookworm --build-arg WHEELHOUSE=...,
#      with a build context that holds the wheelhouse (the normal context never does).
# GNPN_DOCKER_BUILD=online or offline forces one path.
set -euo pipefail
# shellcheck source=deploy/docker/common.sh
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

MODE=${GNPN_DOCKER_BUILD:-auto}
WHEELHOUSE=$REPO/$WHEELHOUSE_REL

now() { date +%s; }
T0=$(now)

# The URI of the Debian archive (not -security) that apt uses for bookworm.
debian_mirror() {
    local uri=""
    if compgen -G "/etc/apt/sources.list.d/*.sources" >/dev/null; then
        # deb822 stanzas: the first "Types: deb" one for the bookworm suite.
        uri=$(awk 'BEGIN { RS = "" }
            /(^|\n)Types:[^\n]*deb([ \n]|$)/ && /(^|\n)Suites:[^\n]*bookworm([ \n]|$)/ &&
            !/(^|\n)Enabled: *no/ {
                n = split($0, lines, "\n")
                for (i = 1; i <= n; i++) if (lines[i] ~ /^URIs:/) {
                    split(lines[i], f, /[ \t]+/)
                    if (f[2] !~ /security/) { print f[2]; exit }
                }
            }' /etc/apt/sources.list.d/*.sources)
    fi
    if [ -z "$uri" ]; then
        uri=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null |
            awk '$1 == "deb" { for (i = 2; i <= NF; i++) if ($i ~ /:\/\//) { if ($(i + 1) == "bookworm") { print $i; exit } ; break } }')
    fi
    [ -n "$uri" ] || { log "no Debian bookworm mirror found in /etc/apt/sources.list*"; return 1; }
    echo "$uri"
}

offline_base_image() {
    if docker image inspect "$OFFLINE_BASE" >/dev/null 2>&1; then
        log "base image $OFFLINE_BASE exists: skipped"
        return 0
    fi
    if ! command -v debootstrap >/dev/null 2>&1; then
        apt_install debootstrap || { log "$APT_FAILED"; return 1; }
    fi
    is_root || { log "debootstrap needs root"; return 1; }
    local mirror root t
    mirror=$(debian_mirror)
    t=$(now)
    root=$(mktemp -d "${TMPDIR:-/var/tmp}/gnpn-base.XXXXXX")
    log "debootstrap bookworm (minbase + python3, python3-venv) from $mirror"
    if ! debootstrap --variant=minbase --include=python3,python3-venv bookworm "$root" "$mirror" \
        >"${TMPDIR:-/tmp}/gnpn-debootstrap.log" 2>&1; then
        log "debootstrap failed (see ${TMPDIR:-/tmp}/gnpn-debootstrap.log)"
        rm -rf "$root"
        return 1
    fi
    # What a container never needs: downloaded packages, package lists, docs, man pages.
    rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/* \
        "$root"/usr/share/doc/* "$root"/usr/share/man/* "$root"/usr/share/info/* \
        "$root"/var/log/* "$root"/tmp/*
    tar -C "$root" -c . | docker import --change 'CMD ["python3"]' - "$OFFLINE_BASE" >/dev/null
    rm -rf "$root"
    log "base image $OFFLINE_BASE made in $(($(now) - t)) s"
}

# Exactly the wheels of the lock's runtime and build sets (requirements/runtime.txt, build.txt:
# what CI tests with), each with --no-deps so nothing beyond the lock comes in, for CPython 3.11
# on x86_64 glibc (both bases); complete when .complete holds the lock files' hash.
offline_wheelhouse() {
    local locks key t pins wheels
    if ! "$PYTHON" -m pip --version >/dev/null 2>&1 && [ -x "$REPO/.venv/bin/python" ]; then
        PYTHON=$REPO/.venv/bin/python  # a python3 without pip: the project's virtualenv has one
    fi
    locks=("$REPO/requirements/runtime.txt" "$REPO/requirements/build.txt")
    key=$(cat "${locks[@]}" | sha256sum | cut -d' ' -f1)
    if [ -f "$WHEELHOUSE/.complete" ] && [ "$(cat "$WHEELHOUSE/.complete")" = "$key" ]; then
        log "wheelhouse $WHEELHOUSE_REL is complete: skipped"
        return 0
    fi
    t=$(now)
    rm -rf "$WHEELHOUSE"
    mkdir -p "$WHEELHOUSE"
    log "pip download (the locked runtime and build sets) into $WHEELHOUSE_REL"
    "$PYTHON" -m pip download --quiet --disable-pip-version-check --dest "$WHEELHOUSE" --no-deps \
        --only-binary=:all: --python-version 3.11 --implementation cp --abi cp311 \
        --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 \
        --platform manylinux2014_x86_64 --platform manylinux1_x86_64 --platform linux_x86_64 \
        -r "${locks[0]}" -r "${locks[1]}" \
        2> >(grep -v 'is ignored: it is neither a file nor a directory' >&2)
    # One wheel per pin and nothing else: the image gets the lock, no more, no less.
    # (setuptools is both a runtime pin, torch needs it, and the build backend: counted once.)
    pins=$(cat "${locks[@]}" | grep '^[^#].*==' | sort -u | wc -l)
    wheels=$(find "$WHEELHOUSE" -name '*.whl' | wc -l)
    if [ "$wheels" -ne "$pins" ]; then
        log "the wheelhouse has $wheels wheels for the lock's $pins pins"
        return 1
    fi
    # PyPI's torch is the CUDA build: only the CPU one will do (pip's configuration must offer it).
    if ! compgen -G "$WHEELHOUSE/torch-*+cpu-*.whl" >/dev/null; then
        log "the wheelhouse has no CPU-only torch (pip's configuration offers no +cpu wheel)"
        return 1
    fi
    echo "$key" >"$WHEELHOUSE/.complete"
    log "wheelhouse: $wheels wheels, $(du -sh "$WHEELHOUSE" | cut -f1), in $(($(now) - t)) s"
}

online_build() {
    log "online build: docker build -t $IMAGE ."
    docker build -t "$IMAGE" "$REPO"
}

offline_build() {
    offline_base_image
    offline_wheelhouse
    log "offline build: base $OFFLINE_BASE, wheelhouse $WHEELHOUSE_REL"
    # The context: what .dockerignore lets in for a normal build, plus the wheelhouse.
    tar -C "$REPO" -c --exclude=__pycache__ --exclude='*.pyc' \
        Dockerfile pyproject.toml requirements/runtime.txt requirements/build.txt README.md \
        service model_store "$WHEELHOUSE_REL" |
        docker build -f Dockerfile -t "$IMAGE" \
            --build-arg BASE_IMAGE="$OFFLINE_BASE" --build-arg WHEELHOUSE="$WHEELHOUSE_REL" -
}

if ! ensure_docker; then
    log "cannot build: this needs $DOCKER_UNAVAILABLE"
    exit 2
fi

case $MODE in
    online) online_build ;;
    offline) offline_build ;;
    auto)
        if timeout 120 docker pull --quiet "$ONLINE_BASE" >/dev/null 2>&1; then
            online_build || { log "online build failed: trying the offline build"; offline_build; }
        else
            log "cannot pull $ONLINE_BASE (no registry reachable): offline build"
            offline_build
        fi
        ;;
    *) log "GNPN_DOCKER_BUILD must be auto, online or offline, not $MODE"; exit 2 ;;
esac

size=$(docker image inspect --format '{{.Size}}' "$IMAGE")
log "built $IMAGE: $((size / 1000000)) MB ($(docker image ls --format '{{.Size}}' "$IMAGE")) in $(($(now) - T0)) s"
