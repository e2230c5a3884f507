//! Day and night pairs of generated levels, for lighting scenarios: one geometry, a sun and a
//! sky by day, lamps (and emissive panels) at night.
//!
//! [`name_lights`] names a level's light nodes (`sun` for a directional light, `lamp_N` for
//! the others) and its emissive materials (`panel_N`), so that a scenarios file can turn them
//! on and off by name; [`day_night`] finds, from a seed on, a generated level lit both ways and
//! writes its two scenarios.

use crate::Gltf;
use crate::procedural::{Level, level};
use serde_json::{Value, json};

/// A level with a sun and lamps, and the two scenarios that split them.
pub struct DayNight {
    pub level: Level,
    /// The level's seed (the first at or after the one asked for that has both lightings).
    pub seed: u64,
    /// `{"scenarios": [day, night]}`: day is the sun and the level's sky, lamps and panels
    /// off; night is the lamps and panels, a black sky.
    pub scenarios: Value,
}

impl DayNight {
    /// Writes the level (`level.glb`) and its scenarios (`scenarios.json`) into `dir`, and
    /// returns their paths.
    pub fn write(&self, dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
        let (scene, file) = (dir.join("level.glb"), dir.join("scenarios.json"));
        self.level.gltf.write(&scene).expect("write the level");
        let json = serde_json::to_vec_pretty(&self.scenarios).expect("JSON");
        std::fs::write(&file, json).expect("write the scenarios");
        (scene, file)
    }
}

/// Names every light node by its light's type (`sun`, or `lamp_N` in order) and every emissive
/// material `panel_N`; returns how many of each (suns, lamps, panels).
pub fn name_lights(g: &mut Gltf) -> (usize, usize, usize) {
    let types: Vec<String> = g.json["extensions"]["KHR_lights_punctual"]["lights"]
        .as_array()
        .map(|v| {
            v.iter()
                .map(|l| l["type"].as_str().unwrap_or("").to_string())
                .collect()
        })
        .unwrap_or_default();
    let (mut suns, mut lamps, mut panels) = (0, 0, 0);
    if let Some(nodes) = g.json["nodes"].as_array_mut() {
        for n in nodes {
            let Some(k) = n["extensions"]["KHR_lights_punctual"]["light"].as_u64() else {
                continue;
            };
            if types.get(k as usize).map(String::as_str) == Some("directional") {
                n["name"] = json!(if suns == 0 {
                    "sun".to_string()
                } else {
                    format!("sun_{suns}")
                });
                suns += 1;
            } else {
                n["name"] = json!(format!("lamp_{lamps}"));
                lamps += 1;
            }
        }
    }
    if let Some(materials) = g.json["materials"].as_array_mut() {
        for m in materials {
            let emits = m["emissiveFactor"]
                .as_array()
                .is_some_and(|e| e.iter().any(|x| x.as_f64().unwrap_or(0.0) > 0.0));
            if emits {
                m["name"] = json!(format!("panel_{panels}"));
                panels += 1;
            }
        }
    }
    (suns, lamps, panels)
}

/// The first generated level at or after `seed` that is open, by day, with one sun and at
/// least one lamp or panel inside, its lights named ([`name_lights`]) and its two scenarios.
pub fn day_night(seed: u64) -> DayNight {
    let mut s = seed;
    loop {
        let mut l = level(s);
        let inside = l.lights.1 + l.lights.2 + l.lights.3;
        if l.open && !l.night && l.lights.0 == 1 && inside > 0 {
            let (_, lamps, panels) = name_lights(&mut l.gltf);
            let mut day = json!({"name": "day", "sky": l.sky, "lights": ["sun"]});
            let mut night = json!({"name": "night", "sky": [0.0, 0.0, 0.0], "exclude": ["sun"]});
            if panels > 0 {
                day["emissive"] = json!({"panel_*": 0.0});
            }
            if lamps == 0 {
                // Panels alone light the night: every punctual light is the sun.
                night.as_object_mut().expect("object").remove("exclude");
                night["lights"] = json!([]);
            }
            return DayNight {
                level: l,
                seed: s,
                scenarios: json!({"scenarios": [day, night]}),
            };
        }
        s += 1;
    }
}
