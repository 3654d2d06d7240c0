//! COCO mean average precision of boxes, as pycocotools computes it
//! (`COCOeval`, iouType "bbox", area "all", maxDets 100): per image and
//! class, detections best first greedily take the unmatched ground truth of
//! highest IoU >= t; precision made monotone, sampled at the 101 recall
//! points 0, 0.01, ..., 1; averaged over the classes that have ground truth,
//! and over t = 0.50, 0.55, ..., 0.95 for mAP@0.5:0.95. Pure: no I/O.

use std::collections::BTreeMap;

use super::Detection;

/// One ground-truth box.
#[derive(Debug, Clone, PartialEq)]
pub struct GtBox {
    /// Class index (the model's class ids).
    pub class_id: usize,
    /// `[x1, y1, x2, y2]` in image pixels.
    pub bbox: [f32; 4],
}

/// mAP figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MapResult {
    /// mAP at IoU 0.5.
    pub map50: f64,
    /// mAP averaged over IoU 0.50:0.05:0.95.
    pub map50_95: f64,
    /// Classes with ground truth (the ones averaged).
    pub classes: usize,
    /// Ground-truth boxes.
    pub ground_truth: usize,
    /// Detections evaluated.
    pub detections: usize,
}

/// pycocotools' IoU of corner boxes (as xywh, no +1).
fn iou(a: &[f32; 4], b: &[f32; 4]) -> f64 {
    let (ax, ay, aw, ah) = (
        a[0] as f64,
        a[1] as f64,
        (a[2] - a[0]) as f64,
        (a[3] - a[1]) as f64,
    );
    let (bx, by, bw, bh) = (
        b[0] as f64,
        b[1] as f64,
        (b[2] - b[0]) as f64,
        (b[3] - b[1]) as f64,
    );
    let iw = ((ax + aw).min(bx + bw) - ax.max(bx)).max(0.0);
    let ih = ((ay + ah).min(by + bh) - ay.max(by)).max(0.0);
    let inter = iw * ih;
    let union = aw * ah + bw * bh - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// One scored detection of a class: (score, global order, matched at each IoU threshold).
type Scored = (f32, usize, Vec<bool>);

/// Evaluate: `gts[i]` and `dets[i]` belong to image i.
pub fn evaluate(gts: &[Vec<GtBox>], dets: &[Vec<Detection>]) -> MapResult {
    let thresholds: Vec<f64> = (0..10).map(|i| 0.5 + 0.05 * i as f64).collect();
    // class -> (number of gt, [(score, matched per threshold)])
    let mut per_class: BTreeMap<usize, (usize, Vec<Scored>)> = BTreeMap::new();
    let mut n_gt = 0;
    let mut n_det = 0;
    let mut order = 0usize;
    for (img, g_img) in gts.iter().enumerate() {
        let d_img: &[Detection] = dets.get(img).map(Vec::as_slice).unwrap_or(&[]);
        let mut classes: Vec<usize> = g_img.iter().map(|g| g.class_id).collect();
        classes.extend(d_img.iter().map(|d| d.class_id));
        classes.sort_unstable();
        classes.dedup();
        for c in classes {
            let g: Vec<&GtBox> = g_img.iter().filter(|g| g.class_id == c).collect();
            let mut d: Vec<&Detection> = d_img.iter().filter(|d| d.class_id == c).collect();
            // pycocotools: stable sort by score, descending; keep maxDets.
            d.sort_by(|a, b| b.score.total_cmp(&a.score));
            d.truncate(100);
            n_gt += g.len();
            n_det += d.len();
            let entry = per_class.entry(c).or_insert((0, Vec::new()));
            entry.0 += g.len();
            let ious: Vec<Vec<f64>> = d
                .iter()
                .map(|dd| g.iter().map(|gg| iou(&dd.bbox, &gg.bbox)).collect())
                .collect();
            let mut matched_per_t = Vec::with_capacity(d.len());
            let mut taken = vec![vec![false; g.len()]; thresholds.len()];
            let mut flags = vec![vec![false; thresholds.len()]; d.len()];
            for (ti, &t) in thresholds.iter().enumerate() {
                let t = t.min(1.0 - 1e-10);
                for (di, row) in ious.iter().enumerate() {
                    let mut best = t;
                    let mut m = None;
                    for (gi, &v) in row.iter().enumerate() {
                        if taken[ti][gi] || v < best {
                            continue;
                        }
                        best = v;
                        m = Some(gi);
                    }
                    if let Some(gi) = m {
                        taken[ti][gi] = true;
                        flags[di][ti] = true;
                    }
                }
            }
            for (di, dd) in d.iter().enumerate() {
                matched_per_t.push((dd.score, order, std::mem::take(&mut flags[di])));
                order += 1;
            }
            entry.1.extend(matched_per_t);
        }
    }
    let mut ap = vec![0.0f64; thresholds.len()];
    let mut k = 0usize;
    for (_, (npos, mut ds)) in per_class {
        if npos == 0 {
            continue;
        }
        k += 1;
        // pycocotools concatenates per image then sorts (mergesort, stable)
        ds.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        for (ti, a) in ap.iter_mut().enumerate() {
            let mut tp = 0.0f64;
            let mut fp = 0.0f64;
            let mut rc = Vec::with_capacity(ds.len());
            let mut pr = Vec::with_capacity(ds.len());
            for (_, _, f) in &ds {
                if f[ti] {
                    tp += 1.0;
                } else {
                    fp += 1.0;
                }
                rc.push(tp / npos as f64);
                pr.push(tp / (tp + fp + f64::EPSILON));
            }
            for i in (1..pr.len()).rev() {
                if pr[i] > pr[i - 1] {
                    pr[i - 1] = pr[i];
                }
            }
            let mut sum = 0.0;
            for r in 0..101 {
                // numpy.linspace(0, 1, 101): i * 0.01, the last exactly 1
                let r = if r == 100 { 1.0 } else { r as f64 * 0.01 };
                let idx = rc.partition_point(|&x| x < r);
                if idx < pr.len() {
                    sum += pr[idx];
                }
            }
            *a += sum / 101.0;
        }
    }
    let kf = k.max(1) as f64;
    MapResult {
        map50: if k == 0 { 0.0 } else { ap[0] / kf },
        map50_95: if k == 0 {
            0.0
        } else {
            ap.iter().sum::<f64>() / (kf * thresholds.len() as f64)
        },
        classes: k,
        ground_truth: n_gt,
        detections: n_det,
    }
}
