//! What a mesh's surface looks like to a camera: the materials of an OBJ
//! file's MTL library (diffuse colour `Kd`, diffuse texture `map_Kd` as
//! PNG or JPEG) and each face's texture coordinates, aligned face for face
//! with the welded [`Mesh`] that [`super::load`] makes of the same file.
//!
//! Owns reading those files and sampling a texture (bilinear, wrapping, `v`
//! up as in OBJ). Shading and lighting belong to `sim::dataset`, finding
//! which face a pixel sees to `camera::render`.

use std::path::Path;

use super::{obj, Mesh, MeshError, MeshProblem, MeshReport, Units};

/// An RGB image in memory (rows top to bottom).
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// rgb8, row-major.
    pub rgb: Vec<u8>,
}

impl Texture {
    /// The colour (0..1 per channel) at texture coordinates `uv`: bilinear
    /// between texel centres, wrapping around (`u`, `v` outside 0..1 repeat),
    /// `v = 0` at the bottom row as in OBJ.
    pub fn sample(&self, uv: [f32; 2]) -> [f32; 3] {
        let (w, h) = (self.width as i64, self.height as i64);
        if w == 0 || h == 0 {
            return [0.0; 3];
        }
        let x = uv[0].rem_euclid(1.0) * w as f32 - 0.5;
        let y = (1.0 - uv[1].rem_euclid(1.0)) * h as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (tx, ty) = (x - x0, y - y0);
        let texel = |c: i64, r: i64| {
            let (c, r) = (c.rem_euclid(w) as usize, r.rem_euclid(h) as usize);
            let i = 3 * (r * w as usize + c);
            [0, 1, 2].map(|k| f32::from(self.rgb[i + k]) / 255.0)
        };
        let (c0, r0) = (x0 as i64, y0 as i64);
        let (a, b, c, d) = (
            texel(c0, r0),
            texel(c0 + 1, r0),
            texel(c0, r0 + 1),
            texel(c0 + 1, r0 + 1),
        );
        [0, 1, 2].map(|k| {
            let top = a[k] + (b[k] - a[k]) * tx;
            let bottom = c[k] + (d[k] - c[k]) * tx;
            top + (bottom - top) * ty
        })
    }

    /// The mean colour (0..1 per channel).
    pub fn mean(&self) -> [f32; 3] {
        let n = (self.rgb.len() / 3).max(1) as f64;
        let mut s = [0.0f64; 3];
        for px in self.rgb.chunks_exact(3) {
            for k in 0..3 {
                s[k] += f64::from(px[k]);
            }
        }
        s.map(|v| (v / n / 255.0) as f32)
    }
}

/// One material: a diffuse colour and, optionally, a diffuse texture that
/// replaces it where the face has texture coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// `newmtl` name.
    pub name: String,
    /// `Kd` (0..1), grey 0.64 when absent.
    pub diffuse: [f32; 3],
    /// The `map_Kd` image.
    pub texture: Option<Texture>,
}

/// The look of every face of a mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct Appearance {
    /// The materials; `face_material` indexes them.
    pub materials: Vec<Material>,
    /// Per face of the mesh: its material.
    pub face_material: Vec<u32>,
    /// Per face of the mesh: the texture coordinates of its three corners,
    /// in the order of `Mesh::faces` (empty when the file gives none).
    pub corner_uv: Vec<[[f32; 2]; 3]>,
}

/// `Kd` of a material without one (the MTL default of most exporters).
const DEFAULT_DIFFUSE: [f32; 3] = [0.64, 0.64, 0.64];

impl Appearance {
    /// One uniform colour on every face of a mesh of `faces` faces.
    pub fn uniform(colour: [f32; 3], faces: usize) -> Appearance {
        Appearance {
            materials: vec![Material {
                name: "uniform".into(),
                diffuse: colour,
                texture: None,
            }],
            face_material: vec![0; faces],
            corner_uv: Vec::new(),
        }
    }

    /// Does any face read a texture?
    pub fn is_textured(&self) -> bool {
        !self.corner_uv.is_empty() && self.materials.iter().any(|m| m.texture.is_some())
    }

    /// The surface colour (0..1) of face `face` at barycentric coordinates
    /// `bary` (weights of its corners 0, 1, 2).
    pub fn colour(&self, face: usize, bary: [f64; 3]) -> [f32; 3] {
        let Some(m) = self
            .face_material
            .get(face)
            .and_then(|&k| self.materials.get(k as usize))
        else {
            return DEFAULT_DIFFUSE;
        };
        match (&m.texture, self.corner_uv.get(face)) {
            (Some(t), Some(uv)) => {
                let b = bary.map(|x| x as f32);
                t.sample([0, 1].map(|k| b[0] * uv[0][k] + b[1] * uv[1][k] + b[2] * uv[2][k]))
            }
            _ => m.diffuse,
        }
    }

    /// The mean surface colour: of the textures where present, else of the
    /// diffuse colours, weighted by faces.
    pub fn mean_colour(&self) -> [f32; 3] {
        let means: Vec<[f32; 3]> = self
            .materials
            .iter()
            .map(|m| m.texture.as_ref().map_or(m.diffuse, Texture::mean))
            .collect();
        let mut s = [0.0f64; 3];
        for &k in &self.face_material {
            let c = means.get(k as usize).copied().unwrap_or(DEFAULT_DIFFUSE);
            for i in 0..3 {
                s[i] += f64::from(c[i]);
            }
        }
        let n = self.face_material.len().max(1) as f64;
        s.map(|v| (v / n) as f32)
    }
}

/// Load a mesh as [`super::load`] does and, for an OBJ file with a material
/// library, its appearance (`None` for STL and PLY, and for an OBJ without
/// materials). A material library or texture that is named but cannot be
/// read is an error naming it.
pub fn load_with_appearance(
    path: &Path,
    units: Units,
) -> Result<(Mesh, MeshReport, Option<Appearance>), MeshError> {
    let err = |problem| MeshError {
        path: path.to_path_buf(),
        problem,
    };
    let is_obj = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if !is_obj {
        let (mesh, report) = super::load(path, units)?;
        return Ok((mesh, report, None));
    }
    let bytes = std::fs::read(path).map_err(|e| err(MeshProblem::Io(e)))?;
    if bytes.is_empty() {
        return Err(err(MeshProblem::Empty));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let mtl_problem: std::cell::RefCell<Option<String>> = std::cell::RefCell::new(None);
    let parsed = obj::parse_with_materials(&bytes, &|name| {
        let file = dir.join(name);
        match std::fs::File::open(&file) {
            Ok(f) => tobj::load_mtl_buf(&mut std::io::BufReader::new(f)),
            Err(e) => {
                *mtl_problem.borrow_mut() =
                    Some(format!("material library {}: {e}", file.display()));
                Err(tobj::LoadError::OpenFileFailed)
            }
        }
    });
    if let Some(msg) = mtl_problem.into_inner() {
        return Err(err(MeshProblem::Parse { line: None, msg }));
    }
    let obj::Parsed {
        raw,
        looks,
        materials,
    } = parsed.map_err(err)?;
    let mut out = Vec::with_capacity(materials.len());
    for m in &materials {
        let texture = match &m.diffuse_texture {
            Some(name) => Some(read_texture(&dir.join(name)).map_err(|msg| {
                err(MeshProblem::Parse {
                    line: None,
                    msg: format!("material {}: {msg}", m.name),
                })
            })?),
            None => None,
        };
        out.push(Material {
            name: m.name.clone(),
            diffuse: m.diffuse.map_or(DEFAULT_DIFFUSE, |d| d.map(|x| x as f32)),
            texture,
        });
    }
    let (mesh, report, kept) = super::canonicalize_tracked(raw, units).map_err(err)?;
    if out.is_empty() {
        return Ok((mesh, report, None));
    }
    // A face without a material gets an added default one.
    let default = out.len() as u32;
    let mut any_default = false;
    let mut face_material = Vec::with_capacity(kept.len());
    let mut corner_uv = Vec::with_capacity(kept.len());
    let mut all_uv = true;
    for &r in &kept {
        let look = looks[r as usize];
        face_material.push(look.material.unwrap_or_else(|| {
            any_default = true;
            default
        }));
        match look.uv {
            Some(mut uv) => {
                if report.flipped {
                    uv.swap(1, 2);
                }
                corner_uv.push(uv);
            }
            None => {
                all_uv = false;
                corner_uv.push([[0.0; 2]; 3]);
            }
        }
    }
    if any_default {
        out.push(Material {
            name: "default".into(),
            diffuse: DEFAULT_DIFFUSE,
            texture: None,
        });
    }
    if !all_uv && corner_uv.iter().all(|c| *c == [[0.0; 2]; 3]) {
        corner_uv.clear();
    }
    Ok((
        mesh,
        report,
        Some(Appearance {
            materials: out,
            face_material,
            corner_uv,
        }),
    ))
}

/// Decode a texture image (PNG or JPEG) to rgb8.
fn read_texture(path: &Path) -> Result<Texture, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("texture {}: {e}", path.display()))?;
    let img = image::load_from_memory(&bytes)
        .map_err(|e| format!("texture {}: {e}", path.display()))?
        .into_rgb8();
    Ok(Texture {
        width: img.width(),
        height: img.height(),
        rgb: img.into_raw(),
    })
}
