//! `mirl inspect`: a dataset's statistics as text and a top view of one object configuration
//! (objects and end-effector paths) as a PNG.

use anyhow::{Context, Result, bail};
use mirl_sim::dataset::{Dataset, Manifest, TrajectorySet};
use mirl_sim::features::Feature;
use mirl_sim::scene::{HUMAN_BODY_RADIUS, HUMAN_HEAD_RADIUS, LAPTOP_BASE_HALF, Scene};
use mirl_sim::state::{StateLayout, WAYPOINTS};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// The font every figure's text is drawn with (DejaVu Sans, committed with its licence).
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the committed font as plotters' "sans-serif" (once per process).
pub fn register_fonts() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if !ok {
        bail!("the committed font assets/fonts/DejaVuSans.ttf could not be loaded");
    }
    Ok(())
}

fn percent(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        100.0 * part as f64 / whole as f64
    }
}

/// Human-readable statistics of a loaded dataset.
///
/// Long: the statistics' sections in print order.
pub fn statistics_text(dir: &Path, dataset: &Dataset, manifest: &Manifest) -> String {
    let mut s = String::new();
    let scenario = manifest
        .scenario
        .get("name")
        .and_then(|v| v.as_str())
        .unwrap_or("?");
    let spec = &dataset.spec;
    let _ = writeln!(
        s,
        "dataset {} (scenario {scenario}, seed {}, written by mirl {})",
        dir.display(),
        manifest.seed,
        manifest.crate_version
    );
    if let Some(origin) = &dataset.origin {
        let _ = writeln!(
            s,
            "imported ({}) from {}; feature parameters: table height {}, human {:?}",
            origin.layout,
            origin.source,
            dataset.feature_params.table_height,
            dataset.feature_params.human
        );
        let _ = writeln!(
            s,
            "training set: {} trajectories ({} object configurations); split {} train / {} held out",
            dataset.train.len(),
            dataset.train.configs.len(),
            dataset.split.train.len(),
            dataset.split.validation.len()
        );
        let _ = writeln!(
            s,
            "test set: {} trajectories = {} pairs from {} object configurations",
            dataset.test.len(),
            dataset.test.pairs.len(),
            dataset.test.configs.len()
        );
    } else {
        let _ = writeln!(
            s,
            "training set: {} trajectories = {} configurations x {} pairs x {}; split {} train / {} validation",
            dataset.train.len(),
            spec.configs,
            spec.pairs_per_config,
            spec.trajectories_per_pair,
            dataset.split.train.len(),
            dataset.split.validation.len()
        );
        let _ = writeln!(
            s,
            "test set: {} trajectories = {} pairs from {} novel configurations",
            dataset.test.len(),
            dataset.test.pairs.len(),
            spec.test_configs
        );
        let g = &spec.generator;
        let _ = writeln!(
            s,
            "switches: joint_limits = {}, collision_check = {}, human_feature = {:?}",
            g.joint_limits, g.collision_check, spec.human_feature
        );
        for (name, set) in [("training", &dataset.train), ("test", &dataset.test)] {
            let st = &set.stats;
            let _ = writeln!(s, "{name} generation:");
            let _ = writeln!(
                s,
                "  IK: {} solves, {:.1}% converged within {} m / {} rad (worst accepted {:.2e} m, {:.2e} rad)",
                st.ik_solves,
                100.0 * st.ik_success_rate(),
                g.ik.position_tolerance,
                g.ik.orientation_tolerance,
                st.ik_max_position_error,
                st.ik_max_orientation_error
            );
            let _ = writeln!(
                s,
                "  start-goal pairs: {} proposed, {} accepted; rejected {} too close, {} uninteresting, {} unsolvable",
                st.pairs_proposed,
                st.pairs_accepted,
                st.pairs_rejected_close,
                st.pairs_rejected_uninteresting,
                st.pairs_rejected_unsolvable
            );
            let _ = writeln!(
                s,
                "  deformations: {} tried; rejected {} outside joint limits, {} too close, {} colliding",
                st.deformations_tried,
                st.rejected_joint_limits,
                st.rejected_deviation,
                st.rejected_collision
            );
            let _ = writeln!(
                s,
                "  arm penetrates: table in {} ({:.1}%), laptop in {} ({:.1}%), human in {} ({:.1}%) of {} trajectories",
                st.penetrating_table,
                percent(st.penetrating_table, st.trajectories),
                st.penetrating_laptop,
                percent(st.penetrating_laptop, st.trajectories),
                st.penetrating_human,
                percent(st.penetrating_human, st.trajectories),
                st.trajectories
            );
        }
    }
    let _ = writeln!(s, "feature scaling (fitted on the training split):");
    let test = dataset.normalized_test_features();
    for (k, f) in Feature::ALL.iter().enumerate() {
        let lo = test.iter().map(|v| v[k]).fold(f64::INFINITY, f64::min);
        let hi = test.iter().map(|v| v[k]).fold(f64::NEG_INFINITY, f64::max);
        let _ = writeln!(
            s,
            "  {:<9} min {:>9.4}  max {:>9.4}   test set normalised range [{lo:.3}, {hi:.3}]",
            f.name(),
            dataset.scaling.min[k],
            dataset.scaling.max[k]
        );
    }
    if dataset.demos.recorded {
        let counts: Vec<usize> = dataset
            .demos
            .preferences
            .iter()
            .map(|p| dataset.demos.of(p).len())
            .collect();
        let _ = writeln!(
            s,
            "demonstrations: {} recorded, of {} preferences ({} to {} per preference)",
            counts.iter().sum::<usize>(),
            counts.len(),
            counts.iter().min().unwrap_or(&0),
            counts.iter().max().unwrap_or(&0)
        );
    } else {
        let _ = writeln!(
            s,
            "demonstrations: {} per preference for {} preferences (beta = {})",
            dataset.demos.indices.shape[1],
            dataset.demos.preferences.len(),
            dataset.demos.beta
        );
    }
    let _ = writeln!(
        s,
        "arrays: {} files, SHA-256 verified",
        manifest.arrays.len()
    );
    s
}

fn eef_path(set: &TrajectorySet, i: usize) -> Vec<(f64, f64)> {
    let s = set.trajectory_states(i);
    (0..WAYPOINTS)
        .map(|w| {
            let b = w * StateLayout::DIM;
            (
                s[b + StateLayout::EEF_X] as f64,
                s[b + StateLayout::EEF_Y] as f64,
            )
        })
        .collect()
}

fn disc(cx: f64, cy: f64, r: f64) -> Vec<(f64, f64)> {
    (0..48)
        .map(|k| {
            let a = k as f64 / 48.0 * std::f64::consts::TAU;
            (cx + r * a.cos(), cy + r * a.sin())
        })
        .collect()
}

/// The plotted x and y ranges: the scene and every path, with a margin, widened so that one
/// metre has the same length on both axes of a plot area of `pixels`.
fn view_box(
    paths: &[Vec<Vec<(f64, f64)>>],
    pixels: (u32, u32),
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (-1.3f64, 0.2f64, -1.25f64, 0.65f64);
    for (x, y) in paths.iter().flatten().flatten() {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    let (m, w, h) = (0.08, pixels.0 as f64, pixels.1 as f64);
    let (mut x0, mut x1, mut y0, mut y1) = (x0 - m, x1 + m, y0 - m, y1 + m);
    let scale = ((x1 - x0) / w).max((y1 - y0) / h);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    x0 = cx - 0.5 * scale * w;
    x1 = cx + 0.5 * scale * w;
    y0 = cy - 0.5 * scale * h;
    y1 = cy + 0.5 * scale * h;
    (x0..x1, y0..y1)
}

/// Draws the top view of training configuration `config` into `png` (written atomically).
///
/// Long: one figure, drawn layer by layer.
pub fn top_view(dataset: &Dataset, config: usize, png: &Path) -> Result<()> {
    let set = &dataset.train;
    let objects = *set.configs.get(config).with_context(|| {
        format!(
            "--config {config}: the dataset has {} configurations",
            set.configs.len()
        )
    })?;
    register_fonts()?;
    let pairs: Vec<_> = set.pairs.iter().filter(|p| p.config == config).collect();
    let paths: Vec<Vec<Vec<(f64, f64)>>> = pairs
        .iter()
        .map(|p| {
            (p.first_trajectory..p.first_trajectory + p.trajectories)
                .map(|t| eef_path(set, t))
                .collect()
        })
        .collect();
    let (x_range, y_range) = view_box(&paths, (900 - 80, 1000 - 120));
    let name = png
        .file_name()
        .context("the PNG path has no file name")?
        .to_string_lossy();
    let tmp = png.with_file_name(format!(".{name}.tmp.png"));
    {
        let root = BitMapBackend::new(&tmp, (900, 1000)).into_drawing_area();
        root.fill(&WHITE)?;
        let title = format!(
            "Configuration {config}: human ({:.2}, {:.2}), laptop ({:.2}, {:.2})",
            objects.human[0], objects.human[1], objects.laptop[0], objects.laptop[1]
        );
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 24))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(x_range, y_range)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 18))
            .draw()?;

        let [table, stand] = Scene::table_and_stand();
        let rect =
            |c: [f64; 3], h: [f64; 3]| [(c[0] - h[0], c[1] - h[1]), (c[0] + h[0], c[1] + h[1])];
        let table_color = RGBColor(160, 120, 80);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                rect(table.centre, table.half),
                table_color.mix(0.25).filled(),
            )))?
            .label("table")
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 6), (x + 16, y + 6)], table_color.mix(0.5).filled())
            });
        chart
            .draw_series(std::iter::once(Rectangle::new(
                rect(stand.centre, stand.half),
                BLACK.mix(0.35).filled(),
            )))?
            .label("robot stand")
            .legend(|(x, y)| {
                Rectangle::new([(x, y - 6), (x + 16, y + 6)], BLACK.mix(0.35).filled())
            });
        let laptop_color = RGBColor(40, 90, 200);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                rect(objects.laptop, LAPTOP_BASE_HALF),
                laptop_color.mix(0.5).filled(),
            )))?
            .label("laptop")
            .legend(move |(x, y)| {
                Rectangle::new(
                    [(x, y - 6), (x + 16, y + 6)],
                    laptop_color.mix(0.5).filled(),
                )
            });
        let human_color = RGBColor(220, 60, 60);
        let [hx, hy, _] = objects.human;
        chart
            .draw_series([
                Polygon::new(
                    disc(hx, hy, HUMAN_BODY_RADIUS),
                    human_color.mix(0.3).filled(),
                ),
                Polygon::new(
                    disc(hx, hy, HUMAN_HEAD_RADIUS),
                    human_color.mix(0.6).filled(),
                ),
            ])?
            .label("human (body, head)")
            .legend(move |(x, y)| Circle::new((x + 8, y), 6, human_color.mix(0.5).filled()));

        for (k, (pair, pair_paths)) in pairs.iter().zip(&paths).enumerate() {
            let color = Palette99::pick(k).to_rgba();
            for path in pair_paths {
                chart.draw_series(LineSeries::new(path.iter().copied(), color.stroke_width(2)))?;
            }
            let (s, g) = ((pair.start[0], pair.start[1]), (pair.goal[0], pair.goal[1]));
            chart.draw_series([Circle::new(s, 6, color.filled())])?;
            chart.draw_series([Cross::new(g, 7, color.stroke_width(3))])?;
        }
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label("end-effector paths: start (dot) to goal (cross)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(("sans-serif", 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()
            .with_context(|| format!("writing {}", tmp.display()))?;
    }
    std::fs::rename(&tmp, png)
        .with_context(|| format!("moving {} to {}", tmp.display(), png.display()))?;
    Ok(())
}
