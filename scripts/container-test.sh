#!/usr/bin/env bash
# Build the Dockerfile and run it for real, with Debian's podman (make container-test).
#
#   1. the engine: podman, buildah, debootstrap and runc from Debian, if missing;
#   2. the base image debian:12, if missing: no registry is reachable, so it is
#      debootstrapped (minbase) from the mirror apt already uses and imported;
#   3. the project image from a clean copy of the tree (the tracked files);
#   4. the README's container lines, run as they stand (docker -> podman): the
#      image's default command (make demo) and mpirun -n 2 fibershell verify,
#      and the verify line once more through the docker client if one is
#      installed (podman's API socket as DOCKER_HOST);
#   5. the results, from the mounted folder: the demo's JSON and the verify summary.
#
# Engine settings that work on this machine kind (issue 19): the runc runtime
# (crun fails: "cgroups in hybrid mode not supported") and default ulimits
# nofile=20000:20000, nproc=32768:32768 (else setrlimit fails), passed in a
# containers.conf given by CONTAINERS_CONF.  The base image and the engine
# settings are kept in $FIBERSHELL_CONTAINER_STATE (default /var/tmp/fibershell-container).
#
# A machine that cannot run containers gets one line naming what is missing and
# exit 1, or exit 0 if FIBERSHELL_SKIP_CONTAINER=1 is set.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
state="${FIBERSHELL_CONTAINER_STATE:-/var/tmp/fibershell-container}"
image=fibershell
start=$(date +%s)

say() { echo "container-test: $*"; }
elapsed() { echo "$(( $(date +%s) - start )) s"; }
cannot() {
  if [ "${FIBERSHELL_SKIP_CONTAINER:-0}" = 1 ]; then
    say "skipped (FIBERSHELL_SKIP_CONTAINER=1): this machine cannot run containers: $*"
    exit 0
  fi
  echo "container-test: this machine cannot run containers: $* (set FIBERSHELL_SKIP_CONTAINER=1 to skip)" >&2
  exit 1
}

# --- 1. the engine --------------------------------------------------------------
. "$here/scripts/debian-packages.sh"
mapfile -t missing < <(missing_packages podman buildah debootstrap runc)
if [ ${#missing[@]} -gt 0 ]; then
  [ "$(id -u)" = 0 ] || cannot "missing Debian packages ${missing[*]} and not root to install them"
  say "installing ${missing[*]}"
  apt_install "${missing[@]}" >/dev/null || cannot "apt-get could not install ${missing[*]}"
fi
mkdir -p "$state"
cat > "$state/containers.conf" <<'EOF'
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]

[engine]
runtime = "runc"
EOF
export CONTAINERS_CONF="$state/containers.conf"
podman info >/dev/null 2>&1 || cannot "podman info fails: $(podman info 2>&1 | tail -1)"

# --- 2. the base image ------------------------------------------------------------
if ! podman image exists docker.io/library/debian:12; then
  mirror=$(sed -n 's/^URIs: *//p' /etc/apt/sources.list.d/debian.sources 2>/dev/null | head -1)
  [ -n "$mirror" ] || mirror=$(awk '$1 == "deb" {print $2; exit}' /etc/apt/sources.list 2>/dev/null)
  [ -n "$mirror" ] || cannot "no Debian mirror in the host's apt sources to debootstrap debian:12 from"
  say "building the base image debian:12 with debootstrap from $mirror (once; about 5 min)"
  rootfs="$state/rootfs"
  rm -rf "$rootfs"
  debootstrap --variant=minbase bookworm "$rootfs" "$mirror" >"$state/debootstrap.log" 2>&1 \
    || cannot "debootstrap failed (see $state/debootstrap.log)"
  rm -f "$rootfs/etc/apt/sources.list"
  mkdir -p "$rootfs/etc/apt/sources.list.d"
  cp /etc/apt/sources.list.d/*.sources "$rootfs/etc/apt/sources.list.d/" 2>/dev/null || true
  [ -f /etc/apt/sources.list ] && cp /etc/apt/sources.list "$rootfs/etc/apt/sources.list"
  rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
  tar -C "$rootfs" -c . | podman import - docker.io/library/debian:12 >/dev/null 2>&1
  rm -rf "$rootfs"
  say "base image ready ($(elapsed))"
fi

# --- 3. the project image, from a clean copy of the tree -------------------------------
work=$(mktemp -d /var/tmp/fibershell-container-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
(cd "$here" && git ls-files -z | tar --null -T - -c) | tar -x -C "$work"
mkdir -p "$work/results"

# The README's container lines, one command per line between the markers.
mapfile -t lines < <(sed -n '/<!-- container:begin -->/,/<!-- container:end -->/p' "$here/README.md" \
                     | grep '^docker ' | sed 's/ *#.*$//')
[ ${#lines[@]} -eq 3 ] || { echo "container-test: README: expected 3 docker lines between the container markers, found ${#lines[@]}" >&2; exit 1; }

run_line() {   # $1: the engine command, $2: a README line; run in the clean copy
  local cmd="$1${2#docker}"
  say "$ ${cmd}"
  (cd "$work" && eval "$cmd")
}

checks=0
build_start=$(date +%s)
run_line podman "${lines[0]}" >"$work/build.log" 2>&1 || { tail -30 "$work/build.log"; exit 1; }
checks=$((checks + 1))
podman image prune -f >/dev/null 2>&1 || true   # the images this build replaced (the cached layers stay)
if grep -A1 "RUN bash scripts/install.sh --packages" "$work/build.log" | grep -q "Using cache"; then
  say "the Debian packages' layer came from the engine's cache"
fi
say "image built in $(( $(date +%s) - build_start )) s; size $(podman image inspect "$image" --format '{{.Size}}' | awk '{printf "%.2f GB", $1 / 1e9}')"

# --- 4. and 5. run the README's lines and check what they wrote ---------------------------
run_line podman "${lines[1]}" >"$work/demo.log" 2>&1 || { tail -30 "$work/demo.log"; exit 1; }
"$here/.venv/bin/python" - "$work/results/draping/draping.json" <<'PY' || { tail -20 "$work/demo.log"; exit 1; }
import json, os, stat, sys
path = sys.argv[1]
doc = json.load(open(path))
case = doc["cases"][0]
net = case["fishnet"]
assert case["status"] == "ok" and net["max_abs_difference_deg"] < 2.0, (case["status"], net)
mode = os.stat(path).st_mode
assert mode & stat.S_IROTH and os.stat(os.path.dirname(path)).st_mode & stat.S_IXOTH, oct(mode)
print(f"container-test: demo ok: the {case['case']} drape converged in {case['steps']} steps; on the punch within "
      f"{net['max_abs_difference_deg']:.2f} degrees of the pin-jointed net; draping.json mode {stat.filemode(mode)}")
PY
if grep -E "\(([1-9][0-9]*) effect\(s\) compiled" "$work/demo.log"; then
  echo "container-test: the demo compiled forms in the container: the image's JIT cache misses them" >&2; exit 1
fi
checks=$((checks + 1))

verify_check() {   # $1: the log of a verify run
  grep -E "^[0-9]+ passed, 0 failed$" "$1" || { tail -20 "$1"; echo "container-test: verify failed" >&2; exit 1; }
}
run_line podman "${lines[2]}" >"$work/verify.log" 2>&1 || { tail -30 "$work/verify.log"; exit 1; }
say "verify on 2 ranks in the container: $(verify_check "$work/verify.log")"
checks=$((checks + 1))

if command -v docker >/dev/null; then
  socket="$state/podman.sock"
  rm -f "$socket"
  podman system service --time=0 "unix://$socket" &
  service=$!
  for _ in $(seq 50); do [ -S "$socket" ] && break; sleep 0.2; done
  export DOCKER_HOST="unix://$socket"
  status=0
  run_line docker "${lines[2]}" >"$work/docker.log" 2>&1 || status=$?
  kill "$service" 2>/dev/null || true
  [ $status = 0 ] || { tail -30 "$work/docker.log"; exit 1; }
  say "verify through the docker client: $(verify_check "$work/docker.log")"
  checks=$((checks + 1))
else
  say "no docker client installed: the README's lines ran with podman only"
fi
say "done in $(elapsed)"
say "$checks passed, 0 failed"
