//! The `--plot` figures of `pose-replay`: the estimate and the truth
//! over time (figure 12) and in the camera frame's top and side views
//! (figure 13a).

use aerograsp::recording::tum::TumPose;

/// A series of 2-D points.
type Series = Vec<(f64, f64)>;

/// Draw series (black truth, red estimate) into `area`, each axis scaled to
/// the data with a 5 % margin, a light frame around it.
pub(super) fn draw_series<DB: plotters::prelude::DrawingBackend>(
    area: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    truth: &Series,
    est: &Series,
    equal: bool,
) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let e =
        |e: plotters::drawing::DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot: {e}");
    let (w, h) = area.dim_in_pixel();
    let all = truth.iter().chain(est);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        return Ok(());
    }
    let (mut sx, mut sy) = ((x1 - x0).max(1e-3), (y1 - y0).max(1e-3));
    if equal {
        let k = sx.max(sy);
        x0 -= (k - sx) / 2.0;
        y0 -= (k - sy) / 2.0;
        sx = k;
        sy = k;
    }
    let (x0, y0, sx, sy) = (x0 - 0.05 * sx, y0 - 0.05 * sy, 1.1 * sx, 1.1 * sy);
    let px = |x: f64, y: f64| -> (i32, i32) {
        (
            (5.0 + (x - x0) / sx * (w as f64 - 10.0)) as i32,
            (5.0 + (1.0 - (y - y0) / sy) * (h as f64 - 10.0)) as i32,
        )
    };
    area.draw(&Rectangle::new(
        [(2, 2), (w as i32 - 3, h as i32 - 3)],
        RGBColor(200, 200, 200).stroke_width(1),
    ))
    .map_err(e)?;
    for (series, col) in [(truth, BLACK), (est, RGBColor(220, 40, 30))] {
        let pts: Vec<(i32, i32)> = series.iter().map(|&(x, y)| px(x, y)).collect();
        area.draw(&PathElement::new(pts, col.stroke_width(2)))
            .map_err(e)?;
    }
    Ok(())
}

/// axes.png and trajectory.png (see `--plot`).
pub(super) fn plot(
    dir: &std::path::Path,
    truth: &[TumPose],
    est: &[TumPose],
) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let t0 = truth.first().or(est.first()).map_or(0.0, |p| p.t);
    let axis = |v: &[TumPose], k: usize| -> Series {
        v.iter()
            .map(|p| (p.t - t0, p.pose.translation.vector[k]))
            .collect()
    };
    let path = dir.join("axes.png");
    let (w, h) = (1200u32, 900u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let e = |e: plotters::drawing::DrawingAreaErrorKind<_>| {
            anyhow::anyhow!("{}: {e}", path.display())
        };
        root.fill(&WHITE).map_err(e)?;
        for (k, area) in root.split_evenly((3, 1)).iter().enumerate() {
            draw_series(area, &axis(truth, k), &axis(est, k), false)?;
        }
        root.present().map_err(e)?;
    }
    crate::output::save_png(&path, w, h, buf)?;
    let plane = |v: &[TumPose], a: usize, b: usize, flip: f64| -> Series {
        v.iter()
            .map(|p| {
                let t = p.pose.translation.vector;
                (t[a], flip * t[b])
            })
            .collect()
    };
    let path = dir.join("trajectory.png");
    let (w, h) = (1400u32, 700u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let e = |e: plotters::drawing::DrawingAreaErrorKind<_>| {
            anyhow::anyhow!("{}: {e}", path.display())
        };
        root.fill(&WHITE).map_err(e)?;
        let (left, right) = root.split_horizontally(700);
        // Top view: x right, z (depth) up. Side view: z right, y down (so -y up).
        draw_series(
            &left,
            &plane(truth, 0, 2, 1.0),
            &plane(est, 0, 2, 1.0),
            true,
        )?;
        draw_series(
            &right,
            &plane(truth, 2, 1, -1.0),
            &plane(est, 2, 1, -1.0),
            true,
        )?;
        root.present().map_err(e)?;
    }
    crate::output::save_png(&path, w, h, buf)
}
