#!/usr/bin/env bash
# Trains and evaluates idr on a list of DTU scans and writes one table: Chamfer distance (world
# units, mm for DTU), PSNR over the views, and the training and evaluation time of each scan.
#
# Usage: scripts/benchmark_dtu.sh [-d DATA] [-g GT] [-c CONFIG] [-o OUT] [-t SECONDS] [-s N] SCAN...
#   SCAN        scan numbers, e.g. 24 65 106 (scenes DATA/dtu_scanNN, as scripts/download_dtu.sh lays out)
#   -d DATA     folder of the scans (default: data)
#   -g GT       DTU's reference point clouds (its Points/stl folder: stlNNN_total.ply); without it
#               the table has no Chamfer column values
#   -c CONFIG   training config (default: configs/idr_dtu_fixed_cameras.toml)
#   -o OUT      where the runs and the table go (default: runs/dtu_benchmark)
#   -t SECONDS  time limit of each training run (default: none, the config's iterations)
#   -s N        downscale the images by N (default: 1)
# The binary is $IDR if set, else `idr` on the PATH, else `cargo run --release --`.
# Chamfer follows `idr eval`: the prediction culled by the scan's masks, DTU's density and
# max-dist derived from the reference (see README, Evaluation). Output: OUT/results.md.
set -euo pipefail

data=data gt="" config=configs/idr_dtu_fixed_cameras.toml out=runs/dtu_benchmark limit="" downscale=1
while getopts "d:g:c:o:t:s:" opt; do
    case $opt in
        d) data=$OPTARG ;;
        g) gt=$OPTARG ;;
        c) config=$OPTARG ;;
        o) out=$OPTARG ;;
        t) limit=$OPTARG ;;
        s) downscale=$OPTARG ;;
        *) sed -n '2,16p' "$0" >&2; exit 2 ;;
    esac
done
shift $((OPTIND - 1))
if [ $# -eq 0 ]; then
    sed -n '2,16p' "$0" >&2
    exit 2
fi

if [ -n "${IDR:-}" ]; then
    read -r -a idr <<< "$IDR"
elif command -v idr >/dev/null; then
    idr=(idr)
else
    idr=(cargo run --release --quiet --)
fi

mkdir -p "$out"
table=$out/results.md
{
    echo "| scan | Chamfer | PSNR (dB) | train (s) | eval (s) |"
    echo "| --- | --- | --- | --- | --- |"
} > "$table"

for scan in "$@"; do
    scene=$data/dtu_scan$scan
    run=$out/scan$scan
    train_args=(train --data "$scene" --config "$config" --downscale "$downscale" --out "$run")
    if [ -n "$limit" ]; then
        train_args+=(--time-limit "$limit")
    fi
    start=$(date +%s)
    "${idr[@]}" "${train_args[@]}"
    trained=$(date +%s)
    eval_args=(eval "$run" --out "$run/eval.json" --overwrite)
    if [ -n "$gt" ]; then
        eval_args+=(--gt "$(printf '%s/stl%03d_total.ply' "$gt" "$scan")" --data "$scene")
    fi
    "${idr[@]}" "${eval_args[@]}"
    done_at=$(date +%s)
    python3 - "$run/eval.json" "$scan" $((trained - start)) $((done_at - trained)) >> "$table" <<'PY'
import json, sys
path, scan, train, evaluate = sys.argv[1:]
result = json.load(open(path))
chamfer = (result.get("chamfer") or {}).get("overall")
psnr = result.get("psnr")
fmt = lambda v, d: "-" if v is None else f"{v:.{d}f}"
print(f"| {scan} | {fmt(chamfer, 3)} | {fmt(psnr, 2)} | {train} | {evaluate} |")
PY
done
cat "$table"
