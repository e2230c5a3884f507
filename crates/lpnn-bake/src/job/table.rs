//! The rows of a comparison (one method at one R_t, every metric) and their tables: printed
//! ([`Table`]), Markdown and CSV.

use serde::Serialize;

/// One method at one R_t.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub method: String,
    pub rt: f64,
    pub probes: usize,
    /// The count R_t asks for; `probes` differs from it only with a `count_reason`.
    pub target: usize,
    /// Why the method kept another count than the target (uniform's sub-lattices come in steps).
    pub count_reason: Option<String>,
    pub placement_s: f64,
    /// Bake (classification, radiance, features, EPs) plus placement and tetrahedralization.
    pub total_s: f64,
    /// The headline: display error, percent.
    pub display_percent: f64,
    /// VVP21 cost, chrominance weights (the published metric), percent.
    pub vvp21_percent: f64,
    /// VVP21 cost, RGB weights, percent.
    pub vvp21_rgb_percent: f64,
    pub relative_rmse: f64,
    pub p95_percent: f64,
    pub max_percent: f64,
    pub noise_display_percent: f64,
    pub noise_vvp21_percent: f64,
    pub noise_relative_rmse: f64,
    /// Leaks ([`lpnn_core::eval::Leaks`]), percent: the mean and 95th percentile of the EPs'
    /// hidden weight, and the share of EPs with more than half their weight hidden.
    pub hidden_mean_percent: f64,
    pub hidden_p95_percent: f64,
    pub hidden_above_half_percent: f64,
}

impl Row {
    /// The row of one method's report.
    /// The same placement's row under another name, with the figures of `r` (its error in
    /// one lighting scenario).
    pub fn renamed(&self, method: &str, r: &lpnn_core::eval::Report) -> Row {
        let details = self
            .count_reason
            .as_ref()
            .map(|c| serde_json::json!({ "count_reason": c }));
        Row::new(
            method,
            self.rt,
            (self.probes, self.target),
            details.as_ref(),
            self.placement_s,
            self.total_s,
            r,
        )
    }

    pub fn new(
        method: &str,
        rt: f64,
        (probes, target): (usize, usize),
        details: Option<&serde_json::Value>,
        placement_s: f64,
        total_s: f64,
        r: &lpnn_core::eval::Report,
    ) -> Row {
        let count_reason = (probes != target).then(|| {
            details
                .and_then(|d| d["count_reason"].as_str())
                .map_or_else(
                    || format!("the method kept {probes} of the {target} asked"),
                    str::to_owned,
                )
        });
        let (l, n) = (&r.layout, &r.noise_floor);
        // Placement always measures leaks where it measures the error.
        let k = r.leaks.unwrap_or_default();
        Row {
            method: method.to_string(),
            rt,
            probes,
            target,
            count_reason,
            placement_s,
            total_s,
            display_percent: l.display_percent,
            vvp21_percent: l.vvp21_percent,
            vvp21_rgb_percent: l.vvp21_rgb_percent,
            relative_rmse: l.relative_rmse,
            p95_percent: l.p95_percent,
            max_percent: l.max_percent,
            noise_display_percent: n.display_percent,
            noise_vvp21_percent: n.vvp21_percent,
            noise_relative_rmse: n.relative_rmse,
            hidden_mean_percent: 100.0 * k.mean_share,
            hidden_p95_percent: 100.0 * k.p95_share,
            hidden_above_half_percent: 100.0 * k.above_half,
        }
    }
}

/// The table as `lpnn compare` prints it: a row per method and R_t (with the mean hidden
/// weight, the leaks), the count notes, the noise floor.
pub struct Table<'a>(pub &'a [Row]);

impl std::fmt::Display for Table<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let rows = self.0;
        writeln!(
            f,
            "{:<15} {:>5} {:>7} {:>12} {:>9} {:>10} {:>12} {:>10} {:>10} {:>9}",
            "method",
            "R_t",
            "probes",
            "placement s",
            "total s",
            "display %",
            "VVP21 chr %",
            "VVP21 rgb %",
            "rel RMSE",
            "hidden %"
        )?;
        for r in rows {
            writeln!(
                f,
                "{:<15} {:>5.2} {:>7} {:>12.4} {:>9.2} {:>10.3} {:>12.3} {:>10.3} {:>10.4} {:>9.2}",
                r.method,
                r.rt,
                r.probes,
                r.placement_s,
                r.total_s,
                r.display_percent,
                r.vvp21_percent,
                r.vvp21_rgb_percent,
                r.relative_rmse,
                r.hidden_mean_percent,
            )?;
        }
        for n in count_notes(rows) {
            writeln!(f, "{n}")?;
        }
        if let Some(r) = rows.first() {
            writeln!(
                f,
                "noise floor: display {:.3}%, VVP21 chr {:.3}%, relative RMSE {:.4}",
                r.noise_display_percent, r.noise_vvp21_percent, r.noise_relative_rmse
            )?;
        }
        Ok(())
    }
}

/// The table as Markdown (what `scripts/readme-tables.sh` puts in the README): methods grouped,
/// R_t values and their figures joined by " / ", the noise floor below.
pub fn markdown(rows: &[Row]) -> String {
    let mut s = String::from(
        "| method | R_t | probes | placement s | display % | VVP21 chr % | VVP21 RGB % | relative RMSE |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let mut methods: Vec<&str> = rows.iter().map(|r| r.method.as_str()).collect();
    methods.dedup();
    for m in methods {
        let g: Vec<&Row> = rows.iter().filter(|r| r.method == m).collect();
        let join =
            |f: &dyn Fn(&Row) -> String| g.iter().map(|r| f(r)).collect::<Vec<_>>().join(" / ");
        s.push_str(&format!(
            "| {m} | {} | {} | {} | {} | {} | {} | {} |\n",
            join(&|r| format!("{}", r.rt)),
            join(&|r| r.probes.to_string()),
            join(&|r| format!("{:.4}", r.placement_s)),
            join(&|r| format!("{:.2}", r.display_percent)),
            join(&|r| format!("{:.2}", r.vvp21_percent)),
            join(&|r| format!("{:.2}", r.vvp21_rgb_percent)),
            join(&|r| format!("{:.3}", r.relative_rmse)),
        ));
    }
    let notes = count_notes(rows);
    if !notes.is_empty() {
        s.push('\n');
        for n in notes {
            s.push_str(&format!("- {n}\n"));
        }
    }
    if let Some(r) = rows.first() {
        s.push_str(&format!(
            "\nNoise floor (reference against an independent re-bake): display {:.2}%, VVP21 chrominance {:.2}%, relative RMSE {:.3}.\n",
            r.noise_display_percent, r.noise_vvp21_percent, r.noise_relative_rmse
        ));
    }
    s
}

/// One line per row whose probe count is not its R_t's, with the reason.
fn count_notes(rows: &[Row]) -> Vec<String> {
    rows.iter()
        .filter_map(|r| {
            let why = r.count_reason.as_ref()?;
            Some(format!(
                "{} at R_t {} keeps {} probes, not {}: {why}",
                r.method, r.rt, r.probes, r.target
            ))
        })
        .collect()
}

pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "method,rt,probes,target,placement_s,total_s,display_percent,vvp21_percent,vvp21_rgb_percent,relative_rmse,p95_percent,max_percent,noise_display_percent,noise_vvp21_percent,noise_relative_rmse,hidden_mean_percent,hidden_p95_percent,hidden_above_half_percent\n",
    );
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.method,
            r.rt,
            r.probes,
            r.target,
            r.placement_s,
            r.total_s,
            r.display_percent,
            r.vvp21_percent,
            r.vvp21_rgb_percent,
            r.relative_rmse,
            r.p95_percent,
            r.max_percent,
            r.noise_display_percent,
            r.noise_vvp21_percent,
            r.noise_relative_rmse,
            r.hidden_mean_percent,
            r.hidden_p95_percent,
            r.hidden_above_half_percent
        ));
    }
    s
}
