#!/usr/bin/env bash
# `make docker-test`: build the image (deploy/docker/build-image.sh) and check real containers
# of it (deploy/docker/check_image.py): one PASS/FAIL line per check, a closing summary, exit
# status 1 on any failure. Without a usable Docker engine (not root, no apt-get) it says
# "SKIPPED: ..." and exits 0.
set -uo pipefail
# shellcheck source=deploy/docker/common.sh
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

if ! ensure_docker; then
    echo "SKIPPED: docker-test needs $DOCKER_UNAVAILABLE"
    exit 0
fi
trap stop_started_dockerd EXIT

"$PYTHON" "$REPO/deploy/docker/check_image.py" --build --image "$IMAGE" "$@"
