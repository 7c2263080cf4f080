#!/usr/bin/env bash
# Run a command that sees another L1 data cache in sysfs, to test whether a
# result moves with it: `gemm` sizes the blocks of a matrix product's summed
# dimension from the L1d it reads there (results/pendulum_ablations.md).
#   scripts/with-l1d.sh 32K 8 -- lagvae sweep ...   # an AMD EPYC's L1d
# Needs root (a private mount namespace; the host's sysfs is untouched).
set -euo pipefail
usage() { echo "usage: scripts/with-l1d.sh SIZE WAYS -- COMMAND..." >&2; exit 2; }
[[ $# -ge 4 && $3 == "--" ]] || usage
size=$1 ways=$2
shift 3
[[ $size =~ ^[0-9]+K$ && $ways =~ ^[0-9]+$ ]] || usage
fake=$(mktemp -d /tmp/lagvae-l1d.XXXXXX)
mounts=""
for cpu in /sys/devices/system/cpu/cpu[0-9]*; do
    [[ -d $cpu/cache ]] || continue
    n=${cpu##*/}
    cp -r "$cpu/cache" "$fake/$n" 2>/dev/null || true
    for index in "$fake/$n"/index*; do
        if [[ $(cat "$index/level") == 1 && $(cat "$index/type") == Data ]]; then
            line=$(cat "$index/coherency_line_size")
            echo "$size" > "$index/size"
            echo "$ways" > "$index/ways_of_associativity"
            echo $(( ${size%K} * 1024 / (line * ways) )) > "$index/number_of_sets"
        fi
    done
    mounts+="mount --bind $fake/$n $cpu/cache && "
done
[[ -n $mounts ]] || { echo "with-l1d: no cache folders in /sys/devices/system/cpu" >&2; exit 1; }
trap 'rm -rf "$fake"' EXIT
unshare -m bash -c "${mounts}exec \"\$@\"" bash "$@"
