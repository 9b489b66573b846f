#!/usr/bin/env bash
# Makes sure the system libraries that building harvest-twin needs are present: the
# plots' text goes through fontconfig and FreeType (plotters' `ttf`), so the build needs
# pkg-config and fontconfig's headers, and the plots need one TrueType font. Installs
# them when missing and we are root with apt-get; otherwise says in one sentence how.
set -euo pipefail
. "$(dirname "$0")/apt-ensure.sh"
have_deps() {
  command -v pkg-config >/dev/null 2>&1 && pkg-config --exists fontconfig freetype2 \
    && [ -n "$(find /usr/share/fonts /usr/local/share/fonts -name '*.ttf' -print -quit 2>/dev/null)" ]
}
apt_ensure have_deps "pkg-config, fontconfig's headers and a font" pkg-config libfontconfig1-dev fonts-dejavu-core
