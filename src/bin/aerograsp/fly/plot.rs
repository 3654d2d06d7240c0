//! `fly --plot`: joints.png, joint targets against measured joints per
//! joint and arm with the grasp switches marked (paper figure 15).

use std::path::{Path, PathBuf};

use aerograsp::flight::campaign::Series;
use anyhow::Context;

pub(super) fn plot_joints(
    dir: &Path,
    series: &Series,
    switches: &[f64],
) -> anyhow::Result<PathBuf> {
    use plotters::prelude::*;
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let path = dir.join("joints.png");
    let (w, h) = (1400u32, 1200u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let e = |e: plotters::drawing::DrawingAreaErrorKind<_>| anyhow::anyhow!("plot: {e}");
        root.fill(&WHITE).map_err(e)?;
        let n = series.first().map_or(0, |s| s.1[0].len().max(s.1[1].len()));
        let (t0, t1) = (
            series.first().map_or(0.0, |s| s.0),
            series.last().map_or(1.0, |s| s.0),
        );
        let cols = root.split_evenly((n.max(1), 2));
        for (k, area) in cols.iter().enumerate() {
            let (j, arm) = (k / 2, k % 2);
            let vals = series
                .iter()
                .flat_map(|s| {
                    let mut v = vec![s.1[arm].get(j).copied()];
                    v.push(s.2[arm].as_ref().and_then(|q| q.get(j).copied()));
                    v
                })
                .flatten();
            let (mut lo, mut hi) = (f64::MAX, f64::MIN);
            for v in vals {
                lo = lo.min(v);
                hi = hi.max(v);
            }
            if lo > hi {
                continue;
            }
            let span = (hi - lo).max(0.05);
            let (pw, ph) = area.dim_in_pixel();
            let px = |t: f64, v: f64| -> (i32, i32) {
                (
                    (5.0 + (t - t0) / (t1 - t0).max(1e-9) * (pw as f64 - 10.0)) as i32,
                    (5.0 + (1.0 - (v - lo + 0.05 * span) / (1.1 * span)) * (ph as f64 - 10.0))
                        as i32,
                )
            };
            area.draw(&Rectangle::new(
                [(2, 2), (pw as i32 - 3, ph as i32 - 3)],
                RGBColor(200, 200, 200).stroke_width(1),
            ))
            .map_err(e)?;
            for &ts in switches {
                let (x, _) = px(ts, lo);
                area.draw(&PathElement::new(
                    vec![(x, 2), (x, ph as i32 - 3)],
                    RGBColor(40, 90, 220).stroke_width(2),
                ))
                .map_err(e)?;
            }
            let measured: Vec<(i32, i32)> = series
                .iter()
                .filter_map(|s| s.1[arm].get(j).map(|&v| px(s.0, v)))
                .collect();
            area.draw(&PathElement::new(measured, BLACK.stroke_width(2)))
                .map_err(e)?;
            // Targets, in segments (none while the planner has no target).
            let mut seg: Vec<(i32, i32)> = Vec::new();
            for s in series {
                match s.2[arm].as_ref().and_then(|q| q.get(j)) {
                    Some(&v) => seg.push(px(s.0, v)),
                    None if !seg.is_empty() => {
                        area.draw(&PathElement::new(
                            std::mem::take(&mut seg),
                            RGBColor(220, 40, 30).stroke_width(1),
                        ))
                        .map_err(e)?;
                    }
                    None => {}
                }
            }
            if !seg.is_empty() {
                area.draw(&PathElement::new(
                    seg,
                    RGBColor(220, 40, 30).stroke_width(1),
                ))
                .map_err(e)?;
            }
        }
        root.present().map_err(e)?;
    }
    crate::output::save_png(&path, w, h, buf)?;
    Ok(path)
}
