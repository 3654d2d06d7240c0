//! Output decoders: raw output tensors to [`Detection`]s in image pixels,
//! before NMS. One function per layout (`decode_<layout>`), and
//! [`Layout::infer`] that recognises a layout from the output shapes. Pure:
//! no I/O, no backend knowledge.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::backend::{OutTensor, TensorData};
use super::preprocess::Transform;
use super::{Detection, DetectorError};

/// How a model's outputs are laid out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Layout {
    /// Ultralytics YOLOv8/v11: one `[1, 4 + nc, N]` output, rows cx, cy, w,
    /// h (network pixels) then nc class scores (sigmoid applied).
    UltralyticsV8 {
        /// Number of classes.
        nc: usize,
    },
    /// Ultralytics YOLOv5: one `[1, N, 5 + nc]` output, columns cx, cy, w,
    /// h, objectness, nc class scores; score = objectness * class.
    UltralyticsV5 {
        /// Number of classes.
        nc: usize,
    },
    /// FastestDet: one `[1, 5 + nc, H, W]` grid; per cell objectness, tx,
    /// ty, tw, th, nc class scores (sigmoid applied);
    /// score = obj^0.6 * cls^0.4, cx = (gx + tanh tx) / W, w = sigmoid tw
    /// (fractions of the input).
    FastestDet {
        /// Number of classes.
        nc: usize,
    },
    /// SSD-style: boxes `[1, N, 4]` and scores `[1, N, C]` (output order
    /// given by `boxes`/`scores`).
    Ssd {
        /// Index of the boxes output.
        boxes: usize,
        /// Index of the scores output.
        scores: usize,
        /// Boxes are fractions of the input (true) or network pixels.
        normalized: bool,
        /// Box coordinate order: `xyxy` or `yxyx`.
        yx: bool,
        /// A background column to skip (usually 0), if any.
        background: Option<usize>,
    },
    /// torchvision Faster R-CNN (and SSD/RetinaNet) exports: boxes `[N, 4]`
    /// (x1 y1 x2 y2, network pixels), labels `[N]` (int64), scores `[N]`.
    FasterRcnn {
        /// Index of the boxes output.
        boxes: usize,
        /// Index of the labels output.
        labels: usize,
        /// Index of the scores output.
        scores: usize,
    },
}

impl Layout {
    /// The layout's name as the sidecar spells it.
    pub fn name(&self) -> &'static str {
        match self {
            Layout::UltralyticsV8 { .. } => "ultralytics_v8",
            Layout::UltralyticsV5 { .. } => "ultralytics_v5",
            Layout::FastestDet { .. } => "fastest_det",
            Layout::Ssd { .. } => "ssd",
            Layout::FasterRcnn { .. } => "faster_rcnn",
        }
    }

    /// Number of classes, where the layout fixes it.
    pub fn num_classes(&self) -> Option<usize> {
        match self {
            Layout::UltralyticsV8 { nc }
            | Layout::UltralyticsV5 { nc }
            | Layout::FastestDet { nc } => Some(*nc),
            _ => None,
        }
    }

    /// Recognise the layout from the output shapes (and element types), or
    /// None when it is ambiguous or unknown.
    pub fn infer(outs: &[(Vec<usize>, bool)]) -> Option<Layout> {
        // (shape, is_float)
        match outs {
            [(s, true)] => match s.as_slice() {
                [1, c, h, w] if *c > 5 && *h > 1 && *w > 1 => {
                    Some(Layout::FastestDet { nc: c - 5 })
                }
                [1, a, b] if *a >= 5 && a < b => Some(Layout::UltralyticsV8 { nc: a - 4 }),
                [1, a, b] if *b >= 6 && b < a => Some(Layout::UltralyticsV5 { nc: b - 5 }),
                _ => None,
            },
            [(a, true), (b, true)] => {
                let boxes_first = is_boxes(a) && !is_boxes(b);
                let scores_first = is_boxes(b) && !is_boxes(a);
                let (bi, si) = match (boxes_first, scores_first) {
                    (true, false) => (0, 1),
                    (false, true) => (1, 0),
                    _ => return None,
                };
                let (bs, ss) = (&outs[bi].0, &outs[si].0);
                (ss.len() == 3 && ss[0] == 1 && ss[1] == bs[1]).then_some(Layout::Ssd {
                    boxes: bi,
                    scores: si,
                    normalized: true,
                    yx: false,
                    background: None,
                })
            }
            [_, _, _] => {
                let boxes = outs
                    .iter()
                    .position(|(s, f)| *f && s.len() == 2 && s[1] == 4)?;
                let labels = outs.iter().position(|(s, f)| !*f && s.len() == 1)?;
                let scores = outs.iter().position(|(s, f)| *f && s.len() == 1)?;
                Some(Layout::FasterRcnn {
                    boxes,
                    labels,
                    scores,
                })
            }
            _ => None,
        }
    }

    /// Whether the layout can read these outputs.
    pub fn fits(&self, outs: &[(Vec<usize>, bool)]) -> bool {
        let one = |ok: &dyn Fn(&[usize]) -> bool| outs.len() == 1 && outs[0].1 && ok(&outs[0].0);
        match *self {
            Layout::UltralyticsV8 { nc } => one(&|s| s.len() == 3 && s[0] == 1 && s[1] == 4 + nc),
            Layout::UltralyticsV5 { nc } => one(&|s| s.len() == 3 && s[0] == 1 && s[2] == 5 + nc),
            Layout::FastestDet { nc } => one(&|s| s.len() == 4 && s[0] == 1 && s[1] == 5 + nc),
            Layout::Ssd { boxes, scores, .. } => {
                let (Some(b), Some(s)) = (outs.get(boxes), outs.get(scores)) else {
                    return false;
                };
                is_boxes(&b.0) && s.0.len() == 3 && s.0[1] == b.0[1]
            }
            Layout::FasterRcnn {
                boxes,
                labels,
                scores,
            } => {
                let (Some(b), Some(l), Some(s)) =
                    (outs.get(boxes), outs.get(labels), outs.get(scores))
                else {
                    return false;
                };
                b.0.len() == 2 && b.0[1] == 4 && l.0 == vec![b.0[0]] && s.0 == vec![b.0[0]]
            }
        }
    }
}

/// `[1, N, 4]` or `[1, N, 1, 4]`.
fn is_boxes(s: &[usize]) -> bool {
    matches!(s, [1, _, 4] | [1, _, 1, 4])
}

fn floats<'a>(t: &'a OutTensor, path: &Path) -> Result<&'a [f32], DetectorError> {
    match &t.data {
        TensorData::F32(v) => Ok(v),
        TensorData::I64(_) => Err(DetectorError::LayoutMismatch {
            path: path.to_path_buf(),
            shapes: format!("{:?}", t.shape),
            layout: "a float output".into(),
        }),
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Index and value of the largest element (first on ties); None if empty.
fn argmax(v: impl Iterator<Item = f32>) -> Option<(usize, f32)> {
    v.enumerate().fold(None, |best, (i, x)| match best {
        Some((_, b)) if b >= x => best,
        _ => Some((i, x)),
    })
}

/// Decode `outs` by `layout`, keeping candidates with score > `threshold`,
/// boxes mapped to image pixels by `tf`. Before NMS.
pub fn decode(
    layout: &Layout,
    outs: &[OutTensor],
    tf: &Transform,
    threshold: f32,
    path: &Path,
) -> Result<Vec<Detection>, DetectorError> {
    let sig: Vec<(Vec<usize>, bool)> = outs.iter().map(OutTensor::signature).collect();
    if !layout.fits(&sig) {
        return Err(DetectorError::LayoutMismatch {
            path: path.to_path_buf(),
            shapes: shapes_text(&sig),
            layout: layout.name().into(),
        });
    }
    let mut dets = match *layout {
        Layout::UltralyticsV8 { nc } => {
            decode_ultralytics_v8(floats(&outs[0], path)?, nc, outs[0].shape[2], tf, threshold)
        }
        Layout::UltralyticsV5 { nc } => {
            decode_ultralytics_v5(floats(&outs[0], path)?, nc, outs[0].shape[1], tf, threshold)
        }
        Layout::FastestDet { nc } => {
            let s = &outs[0].shape;
            decode_fastestdet(floats(&outs[0], path)?, nc, s[2], s[3], tf, threshold)
        }
        Layout::Ssd {
            boxes,
            scores,
            normalized,
            yx,
            background,
        } => {
            let c = outs[scores].shape[2];
            decode_ssd(
                floats(&outs[boxes], path)?,
                floats(&outs[scores], path)?,
                c,
                SsdBoxes {
                    normalized,
                    yx,
                    background,
                },
                tf,
                threshold,
            )
        }
        Layout::FasterRcnn {
            boxes,
            labels,
            scores,
        } => {
            let TensorData::I64(l) = &outs[labels].data else {
                return Err(DetectorError::LayoutMismatch {
                    path: path.to_path_buf(),
                    shapes: shapes_text(&sig),
                    layout: "faster_rcnn (int64 labels)".into(),
                });
            };
            decode_faster_rcnn(
                floats(&outs[boxes], path)?,
                l,
                floats(&outs[scores], path)?,
                tf,
                threshold,
            )
        }
    };
    dets.sort_by(|a, b| b.score.total_cmp(&a.score));
    Ok(dets)
}

/// Shapes as text for messages: `[1, 85, 22, 22], [1, 4]`.
pub fn shapes_text(sig: &[(Vec<usize>, bool)]) -> String {
    sig.iter()
        .map(|(s, f)| format!("{s:?}{}", if *f { "" } else { " int64" }))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A centre-size box in network pixels to an image-pixel corner box.
fn cxcywh(cx: f32, cy: f32, w: f32, h: f32, tf: &Transform) -> [f32; 4] {
    tf.to_image([cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0])
}

/// Ultralytics v8/v11 `[1, 4 + nc, n]` (channel-major).
pub fn decode_ultralytics_v8(
    o: &[f32],
    nc: usize,
    n: usize,
    tf: &Transform,
    thr: f32,
) -> Vec<Detection> {
    let at = |r: usize, i: usize| o[r * n + i];
    (0..n)
        .filter_map(|i| {
            let (c, s) = argmax((0..nc).map(|k| at(4 + k, i)))?;
            (s > thr).then(|| Detection {
                class_id: c,
                score: s,
                bbox: cxcywh(at(0, i), at(1, i), at(2, i), at(3, i), tf),
            })
        })
        .collect()
}

/// Ultralytics v5 `[1, n, 5 + nc]` (row-major).
pub fn decode_ultralytics_v5(
    o: &[f32],
    nc: usize,
    n: usize,
    tf: &Transform,
    thr: f32,
) -> Vec<Detection> {
    let w = 5 + nc;
    (0..n)
        .filter_map(|i| {
            let r = &o[i * w..(i + 1) * w];
            let (c, s) = argmax(r[5..].iter().copied())?;
            let score = r[4] * s;
            (score > thr).then(|| Detection {
                class_id: c,
                score,
                bbox: cxcywh(r[0], r[1], r[2], r[3], tf),
            })
        })
        .collect()
}

/// FastestDet `[1, 5 + nc, gh, gw]`: see [`Layout::FastestDet`].
pub fn decode_fastestdet(
    o: &[f32],
    nc: usize,
    gh: usize,
    gw: usize,
    tf: &Transform,
    thr: f32,
) -> Vec<Detection> {
    let plane = gh * gw;
    let mut out = Vec::new();
    for gy in 0..gh {
        for gx in 0..gw {
            let at = |c: usize| o[c * plane + gy * gw + gx];
            let Some((cls, cs)) = argmax((0..nc).map(|k| at(5 + k))) else {
                continue;
            };
            let obj = at(0);
            let score = obj.max(0.0).powf(0.6) * cs.max(0.0).powf(0.4);
            if score <= thr {
                continue;
            }
            let cx = (gx as f32 + at(1).tanh()) / gw as f32 * tf.net_w;
            let cy = (gy as f32 + at(2).tanh()) / gh as f32 * tf.net_h;
            let w = sigmoid(at(3)) * tf.net_w;
            let h = sigmoid(at(4)) * tf.net_h;
            out.push(Detection {
                class_id: cls,
                score,
                bbox: cxcywh(cx, cy, w, h, tf),
            });
        }
    }
    out
}

/// How an SSD model writes its boxes.
#[derive(Debug, Clone, Copy)]
pub struct SsdBoxes {
    /// Fractions of the input (true) or network pixels.
    pub normalized: bool,
    /// `y1 x1 y2 x2` order (TensorFlow) instead of `x1 y1 x2 y2`.
    pub yx: bool,
    /// A background class column to skip.
    pub background: Option<usize>,
}

/// SSD: boxes `[1, n, 4]`, scores `[1, n, c]`. Class ids are column indices
/// (minus one past a background column 0).
pub fn decode_ssd(
    boxes: &[f32],
    scores: &[f32],
    c: usize,
    fmt: SsdBoxes,
    tf: &Transform,
    thr: f32,
) -> Vec<Detection> {
    let n = boxes.len() / 4;
    (0..n)
        .filter_map(|i| {
            let row = &scores[i * c..(i + 1) * c];
            let (k, s) = argmax(row.iter().enumerate().map(|(k, &v)| {
                if Some(k) == fmt.background {
                    f32::NEG_INFINITY
                } else {
                    v
                }
            }))?;
            if s <= thr {
                return None;
            }
            let b = &boxes[i * 4..i * 4 + 4];
            let [x1, y1, x2, y2] = if fmt.yx {
                [b[1], b[0], b[3], b[2]]
            } else {
                [b[0], b[1], b[2], b[3]]
            };
            let (sx, sy) = if fmt.normalized {
                (tf.net_w, tf.net_h)
            } else {
                (1.0, 1.0)
            };
            let class_id = match fmt.background {
                Some(bg) if k > bg => k - 1,
                _ => k,
            };
            Some(Detection {
                class_id,
                score: s,
                bbox: tf.to_image([x1 * sx, y1 * sy, x2 * sx, y2 * sy]),
            })
        })
        .collect()
}

/// torchvision Faster R-CNN: boxes `[n, 4]`, labels `[n]`, scores `[n]`.
/// torchvision labels count the background as 0, so class id = label - 1
/// (label 0 is dropped).
pub fn decode_faster_rcnn(
    boxes: &[f32],
    labels: &[i64],
    scores: &[f32],
    tf: &Transform,
    thr: f32,
) -> Vec<Detection> {
    (0..scores.len())
        .filter(|&i| scores[i] > thr && labels[i] >= 1)
        .map(|i| Detection {
            class_id: (labels[i] - 1) as usize,
            score: scores[i],
            bbox: tf.to_image([
                boxes[4 * i],
                boxes[4 * i + 1],
                boxes[4 * i + 2],
                boxes[4 * i + 3],
            ]),
        })
        .collect()
}
