#!/usr/bin/env bash
# Makes sure the system libraries that building harvest-twin needs are present: the
# plots' text goes through fontconfig and FreeType (plotters' `ttf`), so the build needs
# pkg-config and fontconfig's headers, and the plots need one TrueType font. Installs
# them when missing and we are root with apt-get; otherwise says in one sentence how.
set -euo pipefail
have_deps() {
  command -v pkg-config >/dev/null 2>&1 && pkg-config --exists fontconfig freetype2 \
    && [ -n "$(find /usr/share/fonts /usr/local/share/fonts -name '*.ttf' -print -quit 2>/dev/null)" ]
}
if have_deps; then
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "harvest-twin: installing pkg-config, fontconfig's headers and a font (pkg-config libfontconfig1-dev fonts-dejavu-core)..." >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >/dev/null
  apt-get install -y -qq pkg-config libfontconfig1-dev fonts-dejavu-core >/dev/null
  have_deps && exit 0
fi
echo "harvest-twin's build needs pkg-config, fontconfig's headers and a font: install them with 'sudo apt-get install pkg-config libfontconfig1-dev fonts-dejavu-core' and run the command again." >&2
exit 1
