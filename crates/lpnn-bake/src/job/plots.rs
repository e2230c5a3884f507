//! The comparison's plots (error against placement time, probes and bake time; SVG, and PNG
//! where a font is installed) and a top-down picture of each layout, drawn in memory.

use crate::job::SweepPoint as SweepRow;
use crate::job::table::Row;
use lpnn_core::layout::Layout;
use plotters::prelude::*;

/// A plot that could not be drawn (plotters' own error, as text).
#[derive(Debug, thiserror::Error)]
#[error("plotting: {0}")]
pub struct PlotError(pub String);

type Result<T> = std::result::Result<T, PlotError>;

/// Registers DejaVu Sans for PNG text; false when no font is installed (PNG then skipped).
pub fn register_font() -> bool {
    for p in [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    ] {
        if let Ok(bytes) = std::fs::read(p) {
            let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, leaked).is_ok() {
                return true;
            }
        }
    }
    false
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Error (the headline display error) against x, one series per method, log x when asked.
fn scatter<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    rows: &[Row],
    x_of: fn(&Row) -> f64,
    x_label: &str,
    log_x: bool,
    noise: f64,
    title: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| PlotError(format!("{e:?}")))?;
    let xs: Vec<f64> = rows.iter().map(x_of).collect();
    let (x0, x1) = (
        xs.iter().cloned().fold(f64::INFINITY, f64::min),
        xs.iter().cloned().fold(0.0, f64::max),
    );
    // Headroom above the data for the legend, so that it hides no point.
    let y1 = rows.iter().map(|r| r.display_percent).fold(noise, f64::max) * 1.45 + 1e-9;
    let methods: Vec<String> = {
        let mut m: Vec<String> = rows.iter().map(|r| r.method.clone()).collect();
        m.dedup();
        m
    };
    let err = |e| PlotError(format!("{e:?}"));
    // A log axis over less than a decade shows no tick labels: linear there.
    let log_x = log_x && x1 > 10.0 * x0.max(1e-7);
    let x_label = if log_x {
        x_label.to_string()
    } else {
        x_label.replace(" (log)", "")
    };
    let x_label = x_label.as_str();
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc("display error, %")
                .draw()
                .map_err(err)?;
            for (k, m) in methods.iter().enumerate() {
                let c = COLOURS[k % COLOURS.len()];
                let pts: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| &r.method == m)
                    .map(|r| (x_of(r), r.display_percent))
                    .collect();
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(err)?
                    .label(m.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                    });
                chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))
                    .map_err(err)?;
            }
            let span = if log_x {
                (x0.max(1e-7) * 0.5, x1.max(1e-6) * 2.0)
            } else {
                (0.0, (x1 * 1.1).max(1e-6))
            };
            chart
                .draw_series(LineSeries::new(
                    vec![(span.0, noise), (span.1, noise)],
                    BLACK.stroke_width(1),
                ))
                .map_err(err)?
                .label("noise floor")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }};
    }
    let mut b = ChartBuilder::on(&root);
    b.margin(12)
        .caption(title, ("sans-serif", 18))
        .x_label_area_size(40)
        .y_label_area_size(60);
    if log_x {
        let r = (x0.max(1e-7) * 0.5)..(x1.max(1e-6) * 2.0);
        draw!(b.build_cartesian_2d(r.log_scale(), 0.0..y1).map_err(err)?);
    } else {
        draw!(
            b.build_cartesian_2d(0.0..((x1 * 1.1).max(1e-6)), 0.0..y1)
                .map_err(err)?
        );
    }
    root.present().map_err(err)?;
    Ok(())
}

/// `name.svg` and, with a font, `name.png` of one error plot.
#[allow(clippy::too_many_arguments)]
fn both(
    name: &str,
    rows: &[Row],
    x_of: fn(&Row) -> f64,
    label: &str,
    log_x: bool,
    noise: f64,
    png: bool,
    title: &str,
) -> Result<Vec<Picture>> {
    let (w, h) = (800u32, 520u32);
    let mut svg = String::new();
    scatter(
        SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area(),
        rows,
        x_of,
        label,
        log_x,
        noise,
        title,
    )?;
    let mut written = vec![(format!("{name}.svg"), svg.into_bytes())];
    if png {
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        scatter(
            BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area(),
            rows,
            x_of,
            label,
            log_x,
            noise,
            title,
        )?;
        written.push((format!("{name}.png"), png_bytes(&rgb, w, h)?));
    }
    Ok(written)
}

/// PNG bytes of an RGB8 picture.
fn png_bytes(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    let mut out = std::io::Cursor::new(Vec::new());
    image::write_buffer_with_format(
        &mut out,
        rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| PlotError(format!("PNG encoding: {e}")))?;
    Ok(out.into_inner())
}

/// The R_t values of the rows, as a title shows them.
fn rts(rows: &[Row]) -> String {
    let mut v: Vec<f64> = rows.iter().map(|r| r.rt).filter(|r| *r > 0.0).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v.iter()
        .map(|r| format!("{r}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A picture's file name and bytes, written with the run's other outputs at its end.
pub type Picture = (String, Vec<u8>);

/// The file names [`plots`] makes (and [`sweep_plot`] with `sweep`), for checking before the run.
pub fn plot_names(png: bool, sweep: bool) -> Vec<String> {
    let mut stems = vec!["error_vs_placement_time", "error_vs_probes"];
    if sweep {
        stems.push("bake_error_vs_time");
    }
    let mut out = Vec::new();
    for s in stems {
        out.push(format!("{s}.svg"));
        if png {
            out.push(format!("{s}.png"));
        }
    }
    out
}

/// The file name of the picture of `method` at `rt` (in the `layouts` folder).
pub fn picture_name(method: &str, rt: f64) -> String {
    format!("{method}_rt{rt:.2}.png")
}

/// The two error plots: against placement time (log) and against probe count, titled with
/// the scene and the R_t values.
pub fn plots(rows: &[Row], png: bool, scene: &str) -> Result<Vec<Picture>> {
    let noise = rows.first().map_or(0.0, |r| r.noise_display_percent);
    let r = rts(rows);
    let mut written = both(
        "error_vs_placement_time",
        rows,
        |r| r.placement_s.max(1e-6),
        "placement time, s (log)",
        true,
        noise,
        png,
        &format!("{scene}: display error against placement time (R_t {r})"),
    )?;
    written.extend(both(
        "error_vs_probes",
        rows,
        |r| r.probes as f64,
        "probes",
        false,
        noise,
        png,
        &format!("{scene}: display error against probes kept (R_t {r})"),
    )?);
    Ok(written)
}

/// The sample sweep's plot: the dense bake's error against its time.
pub fn sweep_plot(rows: &[SweepRow], noise: f64, png: bool, scene: &str) -> Result<Vec<Picture>> {
    let as_rows: Vec<Row> = rows
        .iter()
        .map(|r| Row {
            method: "dense bake".into(),
            rt: 0.0,
            probes: r.samples as usize,
            target: r.samples as usize,
            count_reason: None,
            placement_s: r.bake_s,
            total_s: r.bake_s,
            display_percent: r.display_percent,
            vvp21_percent: r.vvp21_percent,
            vvp21_rgb_percent: 0.0,
            relative_rmse: r.relative_rmse,
            p95_percent: 0.0,
            max_percent: 0.0,
            noise_display_percent: noise,
            noise_vvp21_percent: 0.0,
            noise_relative_rmse: 0.0,
            hidden_mean_percent: 0.0,
            hidden_p95_percent: 0.0,
            hidden_above_half_percent: 0.0,
        })
        .collect();
    both(
        "bake_error_vs_time",
        &as_rows,
        |r| r.placement_s.max(1e-6),
        "bake time, s (log)",
        true,
        noise,
        png,
        &format!("{scene}: the dense bake's display error against its time (samples sweep)"),
    )
}

/// A top-down (x right, z down) PNG of a layout: scene triangles in grey, the `region`'s
/// candidates (the free candidates of a reach other than the whole volume; empty for it) as
/// pale green squares, probes coloured by score (blue low, red high), the points in `leaking`
/// (EPs that read light through walls) as black crosses, the scene's footprint scaled to fill
/// the picture with its aspect kept, and, when a font is registered, a caption and a colour
/// key.
pub fn top_down(
    triangles: &[[glam::DVec3; 3]],
    region: &[glam::DVec3],
    layout: &Layout,
    leaking: &[glam::DVec3],
    caption: Option<&str>,
) -> Result<Vec<u8>> {
    plan(View::TopDown, triangles, region, layout, leaking, caption)
}

/// Which way a [`plan`] looks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// From above: x right, z down.
    TopDown,
    /// From the front (looking along −z): x right, y up. Shows a height band.
    Side,
}

/// [`top_down`], or the same picture seen from the side ([`View::Side`]).
pub fn plan(
    view: View,
    triangles: &[[glam::DVec3; 3]],
    region: &[glam::DVec3],
    layout: &Layout,
    leaking: &[glam::DVec3],
    caption: Option<&str>,
) -> Result<Vec<u8>> {
    // Picture coordinates: right, down.
    let flat = |p: glam::DVec3| match view {
        View::TopDown => glam::DVec2::new(p.x, p.z),
        View::Side => glam::DVec2::new(p.x, -p.y),
    };
    let err = |e| PlotError(format!("{e:?}"));
    let (w, h) = (640u32, 640u32);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut lo = glam::DVec2::splat(f64::INFINITY);
        let mut hi = glam::DVec2::splat(f64::NEG_INFINITY);
        for t in triangles {
            for p in t {
                lo = lo.min(flat(*p));
                hi = hi.max(flat(*p));
            }
        }
        let probe = |p: &lpnn_core::layout::Probe| flat(glam::DVec3::from_array(p.position));
        for p in &layout.probes {
            lo = lo.min(probe(p));
            hi = hi.max(probe(p));
        }
        // Room for the caption above and the key below.
        let (top, bottom, side) = (34.0, 34.0, 10.0);
        let (aw, ah) = (w as f64 - 2.0 * side, h as f64 - top - bottom);
        let size = (hi - lo).max(glam::DVec2::splat(1e-9));
        let scale = (aw / size.x).min(ah / size.y);
        let off = glam::DVec2::new(
            side + (aw - size.x * scale) / 2.0,
            top + (ah - size.y * scale) / 2.0,
        );
        let to = |q: glam::DVec2| -> (i32, i32) {
            (
                ((q.x - lo.x) * scale + off.x) as i32,
                ((q.y - lo.y) * scale + off.y) as i32,
            )
        };
        let grey = RGBAColor(90, 90, 90, 0.08);
        for t in triangles {
            let pts: Vec<(i32, i32)> = t.iter().map(|p| to(flat(*p))).collect();
            root.draw(&Polygon::new(pts, grey.filled())).map_err(err)?;
        }
        let pale = RGBColor(150, 215, 150);
        for q in region {
            let (x, y) = to(flat(*q));
            root.draw(&Rectangle::new(
                [(x - 2, y - 2), (x + 2, y + 2)],
                pale.filled(),
            ))
            .map_err(err)?;
        }
        let (smin, smax) = layout
            .probes
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
                (a.min(p.score), b.max(p.score))
            });
        let colour = |t: f64| RGBColor((255.0 * t) as u8, 40, (255.0 * (1.0 - t)) as u8);
        for p in &layout.probes {
            let t = if smax > smin {
                ((p.score - smin) / (smax - smin)) as f64
            } else {
                1.0
            };
            root.draw(&Circle::new(to(probe(p)), 3, colour(t).filled()))
                .map_err(err)?;
        }
        for q in leaking {
            let (x, y) = to(flat(*q));
            for d in [(-4, -4, 4, 4), (-4, 4, 4, -4)] {
                root.draw(&PathElement::new(
                    [(x + d.0, y + d.1), (x + d.2, y + d.3)],
                    BLACK.stroke_width(2),
                ))
                .map_err(err)?;
            }
        }
        if let Some(c) = caption {
            let font = ("sans-serif", 16).into_font();
            root.draw(&Text::new(c.to_string(), (10, 8), font.clone()))
                .map_err(err)?;
            // The key: a ramp from the lowest to the highest score.
            let y = h as i32 - 24;
            for k in 0..100 {
                let x = 160 + 2 * k;
                root.draw(&Rectangle::new(
                    [(x, y), (x + 2, y + 12)],
                    colour(k as f64 / 99.0).filled(),
                ))
                .map_err(err)?;
            }
            root.draw(&Text::new(
                format!("score {smin:.3}"),
                (70, y),
                font.clone(),
            ))
            .map_err(err)?;
            root.draw(&Text::new(format!("{smax:.3}"), (366, y), font.clone()))
                .map_err(err)?;
            if !leaking.is_empty() {
                root.draw(&Text::new(
                    format!("x: {} EPs over half hidden", leaking.len()),
                    (430, y),
                    font,
                ))
                .map_err(err)?;
            }
        }
        root.present().map_err(err)?;
    }
    png_bytes(&rgb, w, h)
}
