#!/usr/bin/env bash
# Render systemd/*.service as installed (ExecStart pointing at this environment's lgpc) into a
# temp dir and run `systemd-analyze verify` on them; any output at all (warnings included) fails.
# Usage: tests/systemd/verify_units.sh   (LGPC_BIN=/path/to/lgpc to choose the executable)
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
installed_bin="/usr/local/bin/lgpc"

if ! command -v systemd-analyze >/dev/null 2>&1; then
    echo "verify_units: systemd-analyze missing; installing systemd with apt-get" >&2
    sudo_cmd=()
    if [ "$(id -u)" -ne 0 ]; then
        command -v sudo >/dev/null 2>&1 || { echo "verify_units: need root or sudo to install systemd" >&2; exit 1; }
        sudo_cmd=(sudo -n)
    fi
    export DEBIAN_FRONTEND=noninteractive
    "${sudo_cmd[@]}" apt-get update -qq
    "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends systemd >/dev/null
    command -v systemd-analyze >/dev/null 2>&1 || { echo "verify_units: systemd-analyze still missing after installing systemd" >&2; exit 1; }
fi

lgpc_bin="${LGPC_BIN:-}"
if [ -z "$lgpc_bin" ]; then
    lgpc_bin="$(command -v lgpc || true)"
fi
if [ -z "$lgpc_bin" ] && [ -n "${VIRTUAL_ENV:-}" ] && [ -x "$VIRTUAL_ENV/bin/lgpc" ]; then
    lgpc_bin="$VIRTUAL_ENV/bin/lgpc"
fi
if [ -z "$lgpc_bin" ] && command -v python3 >/dev/null 2>&1; then
    scripts="$(python3 -c 'import sysconfig; print(sysconfig.get_path("scripts"))')"
    if [ -x "$scripts/lgpc" ]; then lgpc_bin="$scripts/lgpc"; fi
fi
if [ -z "$lgpc_bin" ] || [ ! -x "$lgpc_bin" ]; then
    echo "verify_units: no lgpc executable found; install lgpc (pip install -e .) or set LGPC_BIN" >&2
    exit 1
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
unit_dir="$work/etc/systemd/system"
mkdir -p "$unit_dir"

units=()
for source in "$repo"/systemd/*.service "$repo"/systemd/*.timer; do
    name="$(basename "$source")"
    sed "s|$installed_bin|$lgpc_bin|g" "$source" > "$unit_dir/$name"
    if grep -q "$installed_bin" "$unit_dir/$name"; then
        echo "verify_units: $name still names $installed_bin after rendering" >&2
        exit 1
    fi
    units+=("$unit_dir/$name")
    case "$name" in
        *@.service) units+=("$unit_dir/${name%@.service}@example.service") ;;
    esac
done
if [ "${#units[@]}" -eq 0 ]; then
    echo "verify_units: no unit files under $repo/systemd" >&2
    exit 1
fi

status=0
output="$(systemd-analyze verify --man=no "${units[@]}" 2>&1)" || status=$?
if [ "$status" -ne 0 ] || [ -n "$output" ]; then
    echo "verify_units: systemd-analyze verify failed (exit $status):" >&2
    printf '%s\n' "$output" >&2
    exit 1
fi
echo "verify_units: ${#units[@]} units verified with $(systemd-analyze --version | head -n1), lgpc at $lgpc_bin"
