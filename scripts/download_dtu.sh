#!/usr/bin/env bash
# Fetches IDR's preprocessed DTU scans (the DTU.zip of lioryariv/idr's data/download_data.sh:
# 15 scans, each with image/, mask/, cameras.npz, cameras_linear_init.npz) and lays each one out
# as DEST/dtu_scanNN, the IDR layout that every idr command reads (`idr inspect DEST/dtu_scan65`).
#
# Usage: scripts/download_dtu.sh [DEST] [ARCHIVE]
#   DEST     where the scans go (default: data); existing scans are left as they are
#   ARCHIVE  a local copy of DTU.zip (or a .tar / .tar.gz of the same tree) instead of downloading
set -euo pipefail

URL=https://www.dropbox.com/s/ujmakiaiekdl6sh/DTU.zip
dest=${1:-data}
archive=${2:-}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

if [ -z "$archive" ]; then
    archive=$work/DTU.zip
    echo "Downloading $URL ..."
    if command -v curl >/dev/null; then
        curl -L --fail -o "$archive" "$URL"
    else
        wget -O "$archive" "$URL"
    fi
fi
if [ ! -f "$archive" ]; then
    echo "error: $archive: archive not found" >&2
    exit 1
fi

echo "Unpacking $archive ..."
mkdir -p "$work/unpacked" "$dest"
case "$archive" in
    *.zip)
        if command -v unzip >/dev/null; then
            unzip -q "$archive" -d "$work/unpacked"
        else
            python3 -m zipfile -e "$archive" "$work/unpacked"
        fi
        ;;
    *.tar | *.tar.gz | *.tgz) tar -xf "$archive" -C "$work/unpacked" ;;
    *)
        echo "error: $archive: expected a .zip, .tar or .tar.gz archive" >&2
        exit 1
        ;;
esac

# IDR's archive holds DTU/scanNN/{image,mask,cameras.npz}; take every scan folder wherever it is.
found=0
while IFS= read -r cameras; do
    scan=$(dirname "$cameras")
    name=dtu_$(basename "$scan")
    if [ ! -d "$scan/image" ]; then
        echo "error: $scan: has cameras.npz but no image/ folder" >&2
        exit 1
    fi
    found=$((found + 1))
    if [ -e "$dest/$name" ]; then
        echo "$dest/$name exists: left as it is"
        continue
    fi
    mv "$scan" "$dest/$name"
    echo "$dest/$name: $(find "$dest/$name/image" -name '*.png' | wc -l) images"
done < <(find "$work/unpacked" -name cameras.npz -path '*scan*' | sort)

if [ "$found" -eq 0 ]; then
    echo "error: $archive: no scan*/cameras.npz inside (not IDR's DTU archive?)" >&2
    exit 1
fi
echo "DTU is ready in $dest ($found scans)"
