//! The look of a dataset image apart from its objects: random colours and
//! backgrounds (solid, gradient, value noise, texture crops, shapes) and
//! the camera's blur. Pure; the draws come from the image's stream.

use super::{uniform_in, Rng};
use crate::mesh::appearance::Texture;

pub(super) fn random_color(rng: &mut Rng) -> [f64; 3] {
    [rng.uniform(), rng.uniform(), rng.uniform()]
}

/// A background image (0..1 colours, row-major): one of a solid colour, a
/// linear gradient, value noise, a crop of one of `textures` (photographic
/// structure that is no object), each overlaid, half the time, with up to 8
/// random rectangles and discs.
pub(super) fn background(
    rng: &mut Rng,
    w: usize,
    h: usize,
    textures: &[&Texture],
) -> Vec<[f64; 3]> {
    let kinds = if textures.is_empty() { 3 } else { 4 };
    let mut out = match rng.next_u64() % kinds {
        0 => vec![random_color(rng); w * h],
        1 => {
            let (a, b) = (random_color(rng), random_color(rng));
            let angle = uniform_in(rng, 0.0, std::f64::consts::TAU);
            let (c, s) = (angle.cos(), angle.sin());
            // Project the corners to find the span of u c + v s.
            let proj = |u: f64, v: f64| u * c + v * s;
            let ends = [
                proj(0.0, 0.0),
                proj(w as f64, 0.0),
                proj(0.0, h as f64),
                proj(w as f64, h as f64),
            ];
            let lo = ends.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = ends.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let mut out = Vec::with_capacity(w * h);
            for v in 0..h {
                for u in 0..w {
                    let t = (proj(u as f64 + 0.5, v as f64 + 0.5) - lo) / (hi - lo).max(1e-9);
                    out.push([0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t));
                }
            }
            out
        }
        2 => {
            let cell = 8 + (rng.next_u64() % 57) as usize;
            let (gw, gh) = (w / cell + 2, h / cell + 2);
            let grid: Vec<[f64; 3]> = (0..gw * gh).map(|_| random_color(rng)).collect();
            let mut out = Vec::with_capacity(w * h);
            for v in 0..h {
                let fy = v as f64 / cell as f64;
                let (gy, ty) = (fy as usize, fy.fract());
                for u in 0..w {
                    let fx = u as f64 / cell as f64;
                    let (gx, tx) = (fx as usize, fx.fract());
                    let at = |x: usize, y: usize| grid[y * gw + x];
                    let (c00, c10, c01, c11) = (
                        at(gx, gy),
                        at(gx + 1, gy),
                        at(gx, gy + 1),
                        at(gx + 1, gy + 1),
                    );
                    out.push([0, 1, 2].map(|k| {
                        let top = c00[k] + (c10[k] - c00[k]) * tx;
                        let bottom = c01[k] + (c11[k] - c01[k]) * tx;
                        top + (bottom - top) * ty
                    }));
                }
            }
            out
        }
        _ => {
            let t = textures[(rng.next_u64() % textures.len() as u64) as usize];
            // A window of 1/8 to 1/2 of the texture, at a random place.
            let span = uniform_in(rng, 0.125, 0.5) as f32;
            let (u0, v0) = (rng.uniform() as f32, rng.uniform() as f32);
            let step = span / w.max(h) as f32;
            let mut out = Vec::with_capacity(w * h);
            for v in 0..h {
                for u in 0..w {
                    let c = t.sample([u0 + u as f32 * step, v0 - v as f32 * step]);
                    out.push(c.map(f64::from));
                }
            }
            out
        }
    };
    if rng.uniform() < 0.5 {
        for _ in 0..(rng.next_u64() % 9) {
            let col = random_color(rng);
            let (cx, cy) = (
                uniform_in(rng, 0.0, w as f64),
                uniform_in(rng, 0.0, h as f64),
            );
            let (rx, ry) = (
                uniform_in(rng, 5.0, w as f64 / 4.0),
                uniform_in(rng, 5.0, h as f64 / 4.0),
            );
            let disc = rng.uniform() < 0.5;
            let (c0, c1) = ((cx - rx).max(0.0) as usize, ((cx + rx) as usize).min(w));
            let (r0, r1) = ((cy - ry).max(0.0) as usize, ((cy + ry) as usize).min(h));
            for v in r0..r1 {
                for u in c0..c1 {
                    let (dx, dy) = ((u as f64 - cx) / rx, (v as f64 - cy) / ry);
                    if !disc || dx * dx + dy * dy <= 1.0 {
                        out[v * w + u] = col;
                    }
                }
            }
        }
    }
    out
}

/// Separable Gaussian blur of a row-major colour image.
pub(super) fn blur(img: &mut [[f64; 3]], w: usize, h: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as i64;
    if r < 1 {
        return;
    }
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|x| x / s).collect();
    let mut tmp = vec![[0.0; 3]; w * h];
    blur_pass(img, &mut tmp, w, h, &k, r, true);
    blur_pass(&tmp, img, w, h, &k, r, false);
}

/// One 1-D pass of [`blur`] along rows (`horizontal`) or columns, clamping
/// at the border.
fn blur_pass(
    src: &[[f64; 3]],
    dst: &mut [[f64; 3]],
    w: usize,
    h: usize,
    k: &[f64],
    r: i64,
    horizontal: bool,
) {
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0; 3];
            for (j, kv) in k.iter().enumerate() {
                let o = j as i64 - r;
                let i = if horizontal {
                    y * w + (x as i64 + o).clamp(0, w as i64 - 1) as usize
                } else {
                    (y as i64 + o).clamp(0, h as i64 - 1) as usize * w + x
                };
                for c in 0..3 {
                    acc[c] += kv * src[i][c];
                }
            }
            dst[y * w + x] = acc;
        }
    }
}
