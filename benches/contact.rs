//! Criterion benchmarks of the `graspgen` hot steps on real YCB meshes:
//! loading + welding a 16k-face STL, and casting every grid ray (all folds)
//! at 1 mm and 5 mm on all cores (`RAYON_NUM_THREADS` to change).
use std::path::PathBuf;

use aerograsp::contact::{self, BoxKind, GridParams};
use aerograsp::mesh::{self, Units};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("datasets")
        .join(name)
}

fn bench(c: &mut Criterion) {
    let path = data("ycb_019_pitcher_base.stl");
    let mut g = c.benchmark_group("mesh");
    g.bench_function("load_weld_pitcher_stl", |b| {
        b.iter(|| mesh::load(&path, Units::Metres).map(|m| m.0.faces.len()))
    });
    g.finish();
    let Ok((m, _)) = mesh::load(&path, Units::Metres) else {
        return;
    };
    let mut g = c.benchmark_group("contacts_pitcher");
    for (res, box_kind) in [
        (0.001, BoxKind::Aabb),
        (0.005, BoxKind::Aabb),
        (0.001, BoxKind::Pca),
    ] {
        let p = GridParams {
            resolution: res,
            box_kind,
            ..GridParams::default()
        };
        let rays = contact::generate(&m, &p, &|_, _| {})
            .map(|s| s.ray_count())
            .unwrap_or(0);
        g.throughput(Throughput::Elements(rays as u64));
        g.bench_function(format!("{}mm_{}", res * 1e3, box_kind.name()), |b| {
            b.iter(|| contact::generate(&m, &p, &|_, _| {}).map(|s| s.hits.len()))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
