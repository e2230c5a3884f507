#!/usr/bin/env bash
# A tiled bake at scale (#23): the generated town (benches/src/bin/town.rs, 1 km across, about
# 775k triangles, a sun, a sky and 441 street lamps) at 2 m spacing (about 1.8M candidates),
# planned in 4 x 4 tiles across its ground plan (--tiles 4,1,4), baked through a local one-node Slurm (scripts/slurm_local.sh;
# deploy/slurm's array job and merge), merged with --eval, and a single-machine bake of the same
# world for the halo's overhead. Puts the table between the `town` markers of docs/tiles.md.
#
#   bash scripts/town_tiles.sh [WORK]      (TOWN_BLOCKS=3 for a small town: a smoke run)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
work=$(realpath -m "${1:-$(mktemp -d)}")
mkdir -p "$work"
cargo build --release --locked -q -p lpnn-cli -p lpnn-benches --bin lpnn --bin town
export LPNN="$root/target/release/lpnn"
target/release/town "$work/town.glb" "${TOWN_BLOCKS:-20}" | tee "$work/town.txt"
source scripts/slurm_local.sh
slurm_up "$work/slurm"
cd "$work"
settings=(--scene "$work/town.glb" --sky 0.3,0.4,0.6 --spacing 2 --samples 64 --eps 1024 --rt 0.8)
start=$(date +%s.%N)
"$LPNN" -q tiles plan "${settings[@]}" --tiles 4,1,4 --out plan.json 2> plan.txt
plan_s=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { print b - a }')
export EVAL=1
start=$(date +%s.%N)
cd "$work"  # the jobs' output files land here
WAIT=1 bash "$root/deploy/slurm/submit.sh" plan.json tiles layout.glb 2 | tee submit.txt
cp "$(ls -t "$work"/lpnn-merge-*.out | head -n 1)" "$work/merge.out"
farm_s=$(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { print b - a }')
slurm_down
"$LPNN" tiles status --plan plan.json --in tiles > status.txt
# The same world on one machine, for the overhead of the halos.
/usr/bin/time -v "$LPNN" -q bake "${settings[@]}" --out single.glb 2> single.txt
python3 - "$work" "$plan_s" "$farm_s" > "$work/table.md" <<'PY'
import json, os, re, struct, sys
work, plan_s, farm_s = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
def glb_json(p):
    b = open(p, "rb").read()
    n = struct.unpack_from("<I", b, 12)[0]
    return json.loads(b[20:20 + n])
def lpnn(doc):
    return doc["extras"]["lpnn"] if "extras" in doc else doc["scenes"][0]["extras"]["lpnn"]
ml, sl = lpnn(glb_json(f"{work}/layout.glb")), lpnn(glb_json(f"{work}/single.glb"))
merged, single = ml["provenance"], sl["provenance"]
tiles = merged["method_details"]["tiles"]["tiles"]
merge_out = open(f"{work}/merge.out").read()
m = re.search(r"merge ([0-9.]+)s, peak memory ([0-9]+) MB", merge_out)
st = open(f"{work}/single.txt").read()
single_rss = int(re.search(r"Maximum resident set size \(kbytes\): ([0-9]+)", st).group(1)) // 1000
tri = re.search(r"([0-9]+) triangles", open(f"{work}/town.txt").read()).group(1)
sizes = sum(os.path.getsize(f"{work}/tiles/{f}") for f in os.listdir(f"{work}/tiles") if f.endswith(".lpnn-tile"))
tsum = sum(t["timings"]["total_s"] for t in tiles)
def metric(p):
    x = p["metrics"]["layout"]
    return f'{x["display_percent"]:.2f}%'
print(f"Town: {tri} triangles, {merged['candidates']} candidates ({merged['free_candidates']} free), 16 tiles (4 x 4 across the ground, --tiles 4,1,4), halo {merged['method_details']['tiles']['halo']} cells, R_t 0.8, 64 directions, lpnn+polish.")
print()
print("| tile | candidates (halo box) | free in core | probes | seconds | peak memory MB |")
print("| ---: | ---: | ---: | ---: | ---: | ---: |")
for t in tiles:
    h = t["halo"]
    n = (h["hi"][0]-h["lo"][0])*(h["hi"][1]-h["lo"][1])*(h["hi"][2]-h["lo"][2])
    print(f'| {t["index"]} | {n} | {t["free_in_core"]} | {t["probes"]} | {t["timings"]["total_s"]:.1f} | {t["peak_rss_bytes"]//1000000} |')
print()
print("| | tiled (16 tasks) | single machine |")
print("| --- | ---: | ---: |")
print(f"| bake seconds (sum of tasks) | {tsum:.1f} | {single['timings']['total_s']:.1f} |")
print(f"| halo overhead (tiled / single) | {tsum / single['timings']['total_s']:.2f}x | 1 |")
print(f"| wall seconds through Slurm (2 cores) | {farm_s:.1f} | |")
print(f"| peak memory MB (largest task; merge) | {max(t['peak_rss_bytes'] for t in tiles)//1000000}; {m.group(2)} | {single_rss} |")
print(f"| merge seconds (read, tetrahedra, eval) | {float(m.group(1)):.1f} | |")
print(f"| probes | {ml['arrays']['probe_count']} | {sl['arrays']['probe_count']} |")
print(f"| display error (1024 EPs) | {metric(merged)} | {metric(single)} |")
print(f"| output MB (tile files; layout.glb) | {sizes/1e6:.1f}; {os.path.getsize(work + '/layout.glb')/1e6:.1f} | {os.path.getsize(work + '/single.glb')/1e6:.1f} |")
print(f"| plan seconds | {plan_s:.1f} | |")
PY
cd "$root"
python3 scripts/splice.py town "$work/table.md" docs/tiles.md
cat "$work/table.md"
