# Sourced by install.sh and container-test.sh: the Debian packages of a list that are not installed.
missing_packages() {
  local p
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || echo "$p"
  done
}

# Install the given packages non-interactively (root only); quiet unless it fails.
apt_install() {
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q >/dev/null && apt-get install -y -q --no-install-recommends "$@"
}
