//! Pre-processing: an RGB8 image to the network's NCHW f32 input (plain
//! resize or letterbox, bilinear with half-pixel centres as OpenCV's
//! `INTER_LINEAR`; RGB or BGR; `(v * scale - mean) / std`), and the
//! [`Transform`] that maps network pixels back to image pixels. Pure: no I/O,
//! no model knowledge.

use image::RgbImage;
use serde::{Deserialize, Serialize};

/// How the image is fitted to the network's input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Resize {
    /// Stretch to the input size (aspect not kept).
    Stretch,
    /// Keep the aspect, centre, pad with `pad_value` (ultralytics).
    Letterbox,
}

/// Channel order the network expects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChannelOrder {
    /// Red, green, blue.
    Rgb,
    /// Blue, green, red (OpenCV-trained models).
    Bgr,
}

/// What the network wants as input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preprocess {
    /// Input width in pixels.
    pub width: usize,
    /// Input height in pixels.
    pub height: usize,
    /// Plain resize, letterbox or none.
    pub resize: Resize,
    /// Channel order.
    pub channels: ChannelOrder,
    /// Multiplies the 0..255 pixel value first.
    pub scale: f32,
    /// Subtracted after scaling, per channel in the network's order.
    pub mean: [f32; 3],
    /// Divides last, per channel in the network's order.
    pub std: [f32; 3],
    /// Letterbox padding value, 0..255 (114 in ultralytics).
    pub pad_value: f32,
}

/// Maps network-input pixels to original-image pixels:
/// `x_image = (x_net - pad_x) / scale_x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// Network pixels per image pixel along x.
    pub scale_x: f32,
    /// Network pixels per image pixel along y.
    pub scale_y: f32,
    /// Left padding in network pixels.
    pub pad_x: f32,
    /// Top padding in network pixels.
    pub pad_y: f32,
    /// Network input width (for normalised outputs).
    pub net_w: f32,
    /// Network input height.
    pub net_h: f32,
    /// Original image width.
    pub image_w: f32,
    /// Original image height.
    pub image_h: f32,
}

impl Transform {
    /// A box in network pixels to image pixels, clamped to the image.
    pub fn to_image(&self, b: [f32; 4]) -> [f32; 4] {
        let x = |v: f32| ((v - self.pad_x) / self.scale_x).clamp(0.0, self.image_w);
        let y = |v: f32| ((v - self.pad_y) / self.scale_y).clamp(0.0, self.image_h);
        [x(b[0]), y(b[1]), x(b[2]), y(b[3])]
    }
}

/// Fill `out` with the NCHW input for `img` (resized as `p` says) and return
/// the transform back to image pixels. `out` is reused between calls.
pub fn preprocess(img: &RgbImage, p: &Preprocess, out: &mut Vec<f32>) -> Transform {
    let (iw, ih) = (img.width() as usize, img.height() as usize);
    let (nw, nh) = (p.width, p.height);
    // (scaled width, scaled height, left, top) of the image inside the input
    let (sw, sh, left, top) = match p.resize {
        Resize::Stretch => (nw, nh, 0, 0),
        Resize::Letterbox => {
            let r = (nw as f64 / iw as f64).min(nh as f64 / ih as f64);
            let sw = ((iw as f64 * r).round() as usize).clamp(1, nw);
            let sh = ((ih as f64 * r).round() as usize).clamp(1, nh);
            // ultralytics: top = round(dh - 0.1), left = round(dw - 0.1)
            let dw = (nw - sw) as f64 / 2.0;
            let dh = (nh - sh) as f64 / 2.0;
            (
                sw,
                sh,
                (dw - 0.1).round() as usize,
                (dh - 0.1).round() as usize,
            )
        }
    };
    let plane = nw * nh;
    out.clear();
    out.resize(3 * plane, 0.0);
    let order: [usize; 3] = match p.channels {
        ChannelOrder::Rgb => [0, 1, 2],
        ChannelOrder::Bgr => [2, 1, 0],
    };
    let norm = |c: usize, v: f32| (v * p.scale - p.mean[c]) / p.std[c];
    if p.resize == Resize::Letterbox {
        for c in 0..3 {
            let v = norm(c, p.pad_value);
            out[c * plane..(c + 1) * plane].fill(v);
        }
    }
    // Bilinear sample positions (half-pixel centres, clamped like OpenCV).
    let axis = |n_out: usize, n_in: usize| -> Vec<(usize, usize, f32)> {
        let s = n_in as f32 / n_out as f32;
        (0..n_out)
            .map(|o| {
                let f = ((o as f32 + 0.5) * s - 0.5).max(0.0);
                let i0 = (f.floor() as usize).min(n_in - 1);
                let i1 = (i0 + 1).min(n_in - 1);
                (i0, i1, f - i0 as f32)
            })
            .collect()
    };
    let xs = axis(sw, iw);
    let ys = axis(sh, ih);
    // Separable: each source row used is resized along x once (same
    // arithmetic as the direct form: x first, then y), then rows are blended.
    let raw = img.as_raw();
    let mut hrows = vec![0f32; ih * sw * 3];
    let mut done = vec![false; ih];
    for &(y0, y1, _) in &ys {
        for y in [y0, y1] {
            if std::mem::replace(&mut done[y], true) {
                continue;
            }
            let src = &raw[y * iw * 3..(y + 1) * iw * 3];
            let dst = &mut hrows[y * sw * 3..(y + 1) * sw * 3];
            for (d, &(x0, x1, fx)) in dst.chunks_exact_mut(3).zip(&xs) {
                for ch in 0..3 {
                    d[ch] = src[x0 * 3 + ch] as f32 * (1.0 - fx) + src[x1 * 3 + ch] as f32 * fx;
                }
            }
        }
    }
    for (oy, &(y0, y1, fy)) in ys.iter().enumerate() {
        let start = (oy + top) * nw + left;
        let r0 = &hrows[y0 * sw * 3..(y0 + 1) * sw * 3];
        let r1 = &hrows[y1 * sw * 3..(y1 + 1) * sw * 3];
        for (c, &src) in order.iter().enumerate() {
            let dst = &mut out[c * plane + start..c * plane + start + sw];
            for (ox, d) in dst.iter_mut().enumerate() {
                *d = norm(c, r0[ox * 3 + src] * (1.0 - fy) + r1[ox * 3 + src] * fy);
            }
        }
    }
    Transform {
        scale_x: sw as f32 / iw as f32,
        scale_y: sh as f32 / ih as f32,
        pad_x: left as f32,
        pad_y: top as f32,
        net_w: nw as f32,
        net_h: nh as f32,
        image_w: iw as f32,
        image_h: ih as f32,
    }
}
