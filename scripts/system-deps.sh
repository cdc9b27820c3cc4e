#!/usr/bin/env bash
# Installs the Debian packages HIPSTRESS needs when they are missing and we may:
# `system-deps.sh` Pango/HarfBuzz and a font for WeasyPrint (the PDF reports);
# `system-deps.sh test` also Chromium for the browser tests.
set -euo pipefail
want=${1:-serve}
need=()
if [ "$want" = test ]; then
    command -v chromium >/dev/null 2>&1 || need+=(chromium)
fi
for lib in libpango-1.0-0 libpangoft2-1.0-0 libharfbuzz-subset0 fonts-dejavu-core; do
    dpkg -s "$lib" >/dev/null 2>&1 || need+=("$lib")
done
[ ${#need[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "missing system packages: ${need[*]} (install them with apt-get)" >&2
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
