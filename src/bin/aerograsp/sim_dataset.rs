//! `aerograsp sim-dataset`: labelled images of meshes for detectors (YOLO
//! and COCO labels), rendered by `sim::dataset`.

use std::path::PathBuf;
use std::time::Instant;

use aerograsp::mesh::{appearance, Units};
use aerograsp::sim::dataset::{
    self, DatasetConfig, DatasetObject, ImageEncoding, LabelFormats, Randomize,
};
use serde_json::json;

use crate::common::UnitsArg;
use crate::output::{print_json, progress_bar, warn};
use crate::Outcome;

/// Label files to write.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    /// YOLO txt labels (labels/<n>.txt).
    Yolo,
    /// One COCO JSON (annotations.json).
    Coco,
    /// Both.
    Both,
}

/// Image file format.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ImageArg {
    /// Lossless PNG.
    Png,
    /// JPEG, quality 95.
    Jpg,
}

/// Domain randomisation.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RandomizeArg {
    /// For training: up to 3 more objects per image (other classes and
    /// distractors), 30 % occluders, 25 % cut by the border, blur, exposure,
    /// white balance and Gaussian noise.
    Full,
    /// One whole object per image, in view, no camera effects.
    None,
}

#[derive(clap::Args)]
pub struct Args {
    /// Object meshes (.obj with .mtl and texture, .stl, .ply), one class
    /// each, named by file stem (by the folder for `textured.obj` or
    /// `model.obj`); a mesh without a texture gets a random colour per image.
    #[arg(long, num_args = 1.., required = true)]
    mesh: Vec<PathBuf>,
    /// Meshes drawn into the images but never labelled (clutter).
    #[arg(long, num_args = 1.., value_name = "MESH")]
    distractor: Vec<PathBuf>,
    /// Domain randomisation.
    #[arg(long, value_enum, default_value = "full")]
    randomize: RandomizeArg,
    /// Images to render (classes in turn).
    #[arg(long)]
    count: usize,
    /// The dataset folder to create (absent or empty).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Seed of every random draw.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Label files.
    #[arg(long, value_enum, default_value = "both")]
    format: FormatArg,
    /// Image files.
    #[arg(long, value_enum, default_value = "png")]
    image_format: ImageArg,
    /// Nearest and farthest object depth in metres.
    #[arg(long, value_name = "MIN,MAX", default_value = "0.4,2.5")]
    distance: String,
    /// Units of the mesh coordinates.
    #[arg(long, value_enum, default_value_t = UnitsArg::M)]
    units: UnitsArg,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let t0 = Instant::now();
    anyhow::ensure!(a.count > 0, "--count 0: give at least one image");
    let d: Vec<f64> = a
        .distance
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 2)
        .ok_or_else(|| {
            anyhow::anyhow!("--distance {:?}: expected MIN,MAX in metres", a.distance)
        })?;
    let units = Units::from(a.units);
    let objects = load_objects(&a.mesh, units)?;
    let distractors = load_objects(&a.distractor, units)?;
    let cfg = DatasetConfig {
        count: a.count,
        seed: a.seed,
        distance_m: (d[0], d[1]),
        randomize: match a.randomize {
            RandomizeArg::Full => Randomize::FULL,
            RandomizeArg::None => Randomize::NONE,
        },
        ..DatasetConfig::default()
    };
    let labels = match a.format {
        FormatArg::Yolo => LabelFormats::Yolo,
        FormatArg::Coco => LabelFormats::Coco,
        FormatArg::Both => LabelFormats::Both,
    };
    let encoding = match a.image_format {
        ImageArg::Png => ImageEncoding::Png,
        ImageArg::Jpg => ImageEncoding::Jpeg,
    };
    let pb = progress_bar(a.count as u64, "rendering");
    let s = dataset::write_dataset(
        &objects,
        &distractors,
        &cfg,
        &a.out,
        labels,
        encoding,
        &|done, _| pb.set_position(done as u64),
    )?;
    pb.finish_and_clear();
    if s.clipped > 0 && a.randomize == RandomizeArg::None {
        warn(&format!(
            "{}: in {} of {} images the object touches the image border (its label is the visible part)",
            a.out.display(),
            s.clipped,
            s.images
        ));
    }
    let seconds = t0.elapsed().as_secs_f64();
    let classes: Vec<_> = objects
        .iter()
        .zip(&s.per_class)
        .map(|(o, n)| json!({ "name": o.name, "boxes": n, "textured": o.appearance.as_ref().is_some_and(|a| a.is_textured()) }))
        .collect();
    if a.json {
        print_json(&json!({
            "out": a.out.display().to_string(),
            "images": s.images,
            "boxes": s.boxes,
            "clipped": s.clipped,
            "classes": classes,
            "seed": a.seed,
            "randomize": match a.randomize { RandomizeArg::Full => "full", RandomizeArg::None => "none" },
            "distractors": distractors.iter().map(|o| o.name.clone()).collect::<Vec<_>>(),
            "width": cfg.intrinsics.width,
            "height": cfg.intrinsics.height,
            "seconds": seconds,
        }))?;
    } else {
        outln!("out        {}", a.out.display());
        outln!(
            "images     {} ({}x{}), {} boxes",
            s.images,
            cfg.intrinsics.width,
            cfg.intrinsics.height,
            s.boxes
        );
        for (o, n) in objects.iter().zip(&s.per_class) {
            outln!("class      {} ({n} boxes)", o.name);
        }
        outln!("time       {seconds:.2} s");
    }
    Ok(Outcome::Success)
}

/// Load meshes with their appearance, named by stem (or folder), unique.
fn load_objects(paths: &[PathBuf], units: Units) -> anyhow::Result<Vec<DatasetObject>> {
    let mut objects: Vec<DatasetObject> = Vec::new();
    for path in paths {
        let (m, report, look) = appearance::load_with_appearance(path, units)?;
        for w in &report.warnings {
            warn(&format!("{}: {w}", path.display()));
        }
        let base = aerograsp::mesh::object_name(path);
        let mut name = base.clone();
        let mut k = 2;
        while objects.iter().any(|o| o.name == name) {
            name = format!("{base}_{k}");
            k += 1;
        }
        objects.push(DatasetObject {
            mesh: m,
            closed: report.watertight,
            name,
            appearance: look,
        });
    }
    Ok(objects)
}
