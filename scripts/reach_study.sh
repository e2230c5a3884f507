#!/usr/bin/env bash
# Where the player goes, measured (#25): benches/src/bin/reach_study.rs bakes generated levels
# (thin walls between differently lit rooms, storeys, the 100k atrium) over the whole volume and
# over a reach region, places both at the same probe counts with lpnn+polish and greedy, and
# measures both at the region's evaluation points. Writes the table of docs/reach.md below its
# marker line (what is above it is kept) and the top-down pictures into docs/img/.
#
#   scripts/reach_study.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p lpnn-benches --bin reach_study
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
start=$(date +%s)
# Measured at 2048 EPs with references of 4096 directions (the bake's own are 256 and 1024:
# at those the atrium's figures moved by 10% from one setting to the next; docs/reach.md).
target/release/reach_study --write "$work" --floor --equal-candidates --surface floors --eps 2048 --ref-samples 4096 >"$work/study.tsv"
secs=$(($(date +%s) - start))
cp "$work"/thin_walls_5m_walkable.png docs/img/reach-thin-walls-walkable.png
cp "$work"/thin_walls_5m_walkable_side.png docs/img/reach-thin-walls-walkable-side.png
cp "$work"/storeys_4m_mesh_side.png docs/img/reach-storeys-navmesh-side.png
cp "$work"/atrium_walkable_side.png docs/img/reach-atrium-walkable-side.png
out=docs/reach.md
marker='<!-- Below: written by scripts/reach_study.sh. -->'
{
    if grep -qF "$marker" "$out" 2>/dev/null; then
        awk -v m="$marker" '{ print } $0 == m { exit }' "$out"
    else
        echo "# Where the player goes"
        echo
        echo "$marker"
    fi
    echo
    echo "## The latest run"
    echo
    echo "\`scripts/reach_study.sh\` ($(date -u +%F), $(nproc) cores, ${secs} s). Each level is baked"
    echo "on one lattice twice, over the whole volume and over the reach; both are placed at the"
    echo "same probe count (a quarter, then a twelfth, of the reach's free candidates) and measured"
    echo "at the same 2048 evaluation points, those in the reach, with references of 4096"
    echo "directions (the methods are driven by the bake's own 256, of 1024). \`all\`: every free"
    echo "candidate kept. \`bake s\`: classification, radiance and features. \`hidden\`: the mean"
    echo "share of an EP's interpolation weight on probes geometry hides from it (leaks). *noise"
    echo "floor*: a second bake of the references against the first. *in reach*: the share of"
    echo "the layout's probes among the reach's candidates. A reach with a spacing (\"0.62 m\") is"
    echo "baked on a finer lattice, with about as many free candidates as the volume has."
    echo
    python3 - "$work/study.tsv" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1]), delimiter="\t"))
print("| level | triangles | reach | method | free candidates | bake s | probes | display % | relative RMSE | hidden % | noise floor % | in reach % | display vs volume |")
print("| --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
vol = {}
for r in rows:
    # Volume rows come just before the reach rows they are measured with (the same EPs).
    key = (r["level"], r["method"], r["probes"] if r["method"] != "all" else "")
    if r["reach"] == "volume":
        vol[key] = float(r["display_percent"])
        ratio = ""
    else:
        ratio = f'{float(r["display_percent"]) / vol[key]:.2f}x'
    print(f'| {r["level"]} | {int(r["triangles"]):,} | {r["reach"]} | {r["method"]} | {int(r["free"]):,} | {r["bake_s"]} | {r["probes"]} | {r["display_percent"]} | {r["relative_rmse"]} | {100 * float(r["hidden_mean"]):.2f} | {r["noise_floor_percent"]} | {r["in_reach_percent"]} | {ratio} |')
PY
} >"$out.tmp"
mv "$out.tmp" "$out"
cat "$out"
