# Sourced by build-image.sh and test-image.sh: paths, names and "make a Docker engine work".
# shellcheck shell=bash

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
IMAGE=${GNPN_IMAGE:-gnpn:latest}
# The Dockerfile's default base, for a normal (online) build.
ONLINE_BASE=python:3.11-slim
# Made here without a registry: debootstrap'ed Debian bookworm with python3 + python3-venv.
OFFLINE_BASE=gnpn-base:bookworm
# Inside the build context, git-ignored and docker-ignored (the offline build sends it itself).
WHEELHOUSE_REL=deploy/docker/wheelhouse
PYTHON=${PYTHON:-python3}
DOCKERD_LOG=${TMPDIR:-/tmp}/gnpn-dockerd.log
DOCKERD_PIDFILE=/var/run/docker.pid
STARTED_DOCKERD=""
DOCKER_UNAVAILABLE=""

log() { echo "[gnpn-docker] $*" >&2; }

is_root() { [ "$(id -u)" = 0 ]; }

# apt-get install PACKAGES (root on Debian only); returns 1 with a reason in APT_FAILED.
apt_install() {
    APT_FAILED=""
    if ! is_root; then APT_FAILED="installing $* needs root"; return 1; fi
    if ! command -v apt-get >/dev/null 2>&1; then APT_FAILED="there is no apt-get to install $*"; return 1; fi
    log "apt-get install $*"
    if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@"; } \
        >"${TMPDIR:-/tmp}/gnpn-apt.log" 2>&1; then
        APT_FAILED="apt-get install $* failed (see ${TMPDIR:-/tmp}/gnpn-apt.log)"
        return 1
    fi
}

# A Docker engine that answers, installing docker.io and starting dockerd when root on Debian.
# Returns 1 with DOCKER_UNAVAILABLE set to "WHAT because WHY".
ensure_docker() {
    if command -v docker >/dev/null 2>&1 && docker info >/dev/null 2>&1; then return 0; fi
    if [ -S /var/run/docker.sock ] && command -v docker >/dev/null 2>&1 && ! is_root; then
        DOCKER_UNAVAILABLE="access to the Docker engine because /var/run/docker.sock refuses user $(id -un) (not root, not in group docker)"
        return 1
    fi
    if ! command -v dockerd >/dev/null 2>&1 || ! command -v docker >/dev/null 2>&1; then
        if ! apt_install docker.io debootstrap; then
            DOCKER_UNAVAILABLE="a Docker engine (Debian's docker.io) because none is running and $APT_FAILED"
            return 1
        fi
    fi
    if ! is_root; then
        DOCKER_UNAVAILABLE="a running Docker engine because dockerd is not running and starting it needs root"
        return 1
    fi
    log "starting dockerd (log: $DOCKERD_LOG)"
    # setsid: its own session, away from make's process group and terminal signals.
    setsid dockerd --pidfile "$DOCKERD_PIDFILE" >"$DOCKERD_LOG" 2>&1 </dev/null &
    local started=$! _
    for _ in $(seq 1 60); do
        if docker info >/dev/null 2>&1; then
            # Ours only if it is still running and owns the pid file: another build may have
            # started a dockerd a moment earlier (ours then exits), and that one is not ours to
            # stop.
            if kill -0 "$started" 2>/dev/null && [ "$(cat "$DOCKERD_PIDFILE" 2>/dev/null)" = "$started" ]; then
                STARTED_DOCKERD=$started
            fi
            return 0
        fi
        sleep 1
    done
    DOCKER_UNAVAILABLE="a running Docker engine because dockerd did not answer within 60 s (see $DOCKERD_LOG)"
    return 1
}

# Stop the dockerd that ensure_docker started (and only that one).
stop_started_dockerd() {
    [ -n "$STARTED_DOCKERD" ] || return 0
    log "stopping the dockerd started here (pid $STARTED_DOCKERD)"
    kill -TERM "$STARTED_DOCKERD" 2>/dev/null || return 0
    local _
    for _ in $(seq 1 30); do
        kill -0 "$STARTED_DOCKERD" 2>/dev/null || return 0
        sleep 1
    done
}
