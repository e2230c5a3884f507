//! Writes the generated town of `lpnn_tests::levels::town` as a GLB, for the tiled bake at
//! scale (`scripts/town_tiles.sh`): `town OUT.glb [BLOCKS]` (default 20 blocks of 40 m with
//! 10 m streets: 1010 m across). Prints its triangles and lights.

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(out) = args.get(1) else {
        eprintln!("usage: town OUT.glb [BLOCKS]");
        std::process::exit(2);
    };
    let blocks = args
        .get(2)
        .map_or(20, |b| b.parse().expect("BLOCKS: a whole number"));
    let g = lpnn_tests::levels::town(blocks, 40.0, 10.0);
    g.write(std::path::Path::new(out)).expect("write the GLB");
    let tris: u64 = g.json["accessors"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|a| a["type"] == "SCALAR")
        .map(|a| a["count"].as_u64().unwrap() / 3)
        .sum();
    let lights = g.json["extensions"]["KHR_lights_punctual"]["lights"]
        .as_array()
        .map_or(0, Vec::len);
    println!("{out}: {blocks} x {blocks} blocks, {tris} triangles, {lights} lights");
}
