#!/usr/bin/env bash
# Sourced by the ensure-*.sh scripts: `apt_ensure CHECK WHAT PACKAGE...` returns 0 when
# the command CHECK succeeds, or, when it does not and we are root with apt-get,
# installs PACKAGE... and checks again; otherwise it says in one sentence how to
# install WHAT and returns 1.
apt_ensure() {
  local check="$1" what="$2"
  shift 2
  "$check" && return 0
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "harvest-twin: installing $what ($*)..." >&2
    DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
    "$check" && return 0
  fi
  echo "harvest-twin needs $what: install it with 'sudo apt-get install $*' and run the command again." >&2
  return 1
}
