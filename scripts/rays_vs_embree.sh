#!/usr/bin/env bash
# lpnn's CPU rays against Embree 3.13.5 on the same triangles and rays (#22's yardstick):
# ../shared/peers/embree/compare.sh runs Embree and lpnn's contender (benches/src/bin/
# ray_contender.rs: SceneBvh and its traversal, what `lpnn bake` traces with) interleaved and
# prints the medians of each side's best variant and their ratios. Scenes: cornell_box.glb, a
# generated 100k-triangle atrium and the generated 1M-triangle atrium; incoherent rays and
# probe rays (shared origins); 1 and 2 threads. Writes the tables of docs/rays.md, below its
# marker line; what is above the marker (the history of changes, end-to-end bakes) is kept.
# Needs Embree's side (its build.sh installs libembree-dev, g++ and numpy if missing).
#
#   scripts/rays_vs_embree.sh [ROUNDS]   (default 3)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-3}
peer=../shared/peers/embree
cargo build --release --locked -q -p lpnn-benches --bin ray_contender
contender=$PWD/target/release/ray_contender
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp ../shared/scenes/cornell_box.glb "$work/cornell_box.glb"
"$contender" --write-atrium 100000 "$work/atrium_100k.glb"
"$contender" --write-atrium 1000000 "$work/atrium_1m.glb"
out=docs/rays.md
marker='<!-- Below: written by scripts/rays_vs_embree.sh. -->'
{
    if grep -qF "$marker" "$out" 2>/dev/null; then
        awk -v m="$marker" '{ print } $0 == m { exit }' "$out"
    else
        echo "# CPU rays against Embree 3.13.5"
        echo
        echo "$marker"
    fi
    echo
    echo "## The latest run"
    echo
    echo "\`scripts/rays_vs_embree.sh\` ($(date -u +%F), $(nproc) cores, $rounds rounds, medians of"
    echo "each side's best variant; ratio = lpnn's speed over Embree's, for the build Embree's time"
    echo "over lpnn's). Rays: 2M incoherent (origins uniform in the box shrunk by 5%), or probe rays"
    echo "(2,000 origins with 1,000 directions each, in order); occlusion up to 5 m."
    for s in cornell_box atrium_100k atrium_1m; do
        python3 "$peer/glb2tris.py" "$work/$s.glb" "$work/$s.tri" >/dev/null
        for kind in incoherent probes; do
            extra=()
            [ "$kind" = probes ] && extra=(--probes 2000)
            python3 "$peer/genrays.py" "$work/$s.tri" "$work/$s.$kind.rays" 2000000 1 "${extra[@]}" >/dev/null
            echo
            echo "### $s, $kind rays"
            echo
            echo '```'
            bash "$peer/compare.sh" "$work/$s.tri" "$work/$s.$kind.rays" 5 2 "$rounds" -- "$contender"
            echo '```'
        done
    done
} >"$out.tmp"
mv "$out.tmp" "$out"
cat "$out"
