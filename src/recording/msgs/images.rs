//! sensor_msgs/Image and CompressedImage: pixel buffers, their encodings,
//! their CDR layout and decoding to rows of pixels or depths. Schema text is
//! in the parent module.

use super::*;

// ---------------------------------------------------------------------------
// sensor_msgs

/// Pixel encodings of [`Image`] this crate reads and writes.
pub mod encoding {
    /// 8-bit red, green, blue.
    pub const RGB8: &str = "rgb8";
    /// 8-bit blue, green, red.
    pub const BGR8: &str = "bgr8";
    /// 16-bit unsigned, one channel (depth in millimetres).
    pub const MONO16_DEPTH: &str = "16UC1";
    /// 32-bit float, one channel (depth in metres).
    pub const DEPTH32F: &str = "32FC1";
}

ros_type! {
    /// sensor_msgs/Image: an uncompressed image, rows of `step` bytes.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct Image = "sensor_msgs/Image" {
        /// Stamp and optical frame.
        pub header: Header = "std_msgs/Header header",
        /// Rows.
        pub height: u32 = "uint32 height",
        /// Columns.
        pub width: u32 = "uint32 width",
        /// Pixel encoding (see [`encoding`]).
        pub encoding: String = "string encoding",
        /// 1 if multi-byte pixels are big endian.
        pub is_bigendian: u8 = "uint8 is_bigendian",
        /// Bytes per row.
        pub step: u32 = "uint32 step",
        /// `step * height` bytes.
        pub data: Vec<u8> = "uint8[] data",
    }
    deps ["std_msgs/Header"]
}

/// Why an [`Image`] cannot be read as the pixels asked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The encoding is not the one asked for.
    #[error("image encoding is {got:?}, expected {expected}")]
    Encoding {
        /// Encoding found.
        got: String,
        /// Encodings accepted.
        expected: &'static str,
    },
    /// A compressed image that does not decode.
    #[error("{format:?} image does not decode: {problem}")]
    Decode {
        /// The message's `format`.
        format: String,
        /// What the decoder said.
        problem: String,
    },
    /// An image with no pixel: zero width or zero height.
    #[error("image of {width}x{height} has no pixel")]
    Empty {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// `data`, `step`, `width` and `height` disagree.
    #[error(
        "image of {width}x{height}, step {step} has {len} data bytes (needs rows of {row} bytes)"
    )]
    Size {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Bytes per row.
        step: u32,
        /// Data bytes.
        len: usize,
        /// Bytes per row the encoding needs.
        row: usize,
    },
}

impl Image {
    /// An rgb8 image from `width * height * 3` bytes, rows top to bottom.
    pub fn from_rgb8(header: Header, width: u32, height: u32, data: Vec<u8>) -> Image {
        Image {
            header,
            height,
            width,
            encoding: encoding::RGB8.into(),
            is_bigendian: 0,
            step: width * 3,
            data,
        }
    }

    /// A 16UC1 depth image (millimetres, 0 = no depth) from `width * height` values.
    pub fn from_depth_mm(header: Header, width: u32, height: u32, depth_mm: &[u16]) -> Image {
        let mut data = vec![0u8; depth_mm.len() * 2];
        for (b, d) in data.chunks_exact_mut(2).zip(depth_mm) {
            b.copy_from_slice(&d.to_le_bytes());
        }
        Image {
            header,
            height,
            width,
            encoding: encoding::MONO16_DEPTH.into(),
            is_bigendian: 0,
            step: width * 2,
            data,
        }
    }

    fn rows(&self, bytes_per_pixel: usize) -> Result<(), ImageError> {
        if self.width == 0 || self.height == 0 {
            return Err(ImageError::Empty {
                width: self.width,
                height: self.height,
            });
        }
        let row = self.width as usize * bytes_per_pixel;
        if (self.step as usize) < row || self.data.len() < self.step as usize * self.height as usize
        {
            return Err(ImageError::Size {
                width: self.width,
                height: self.height,
                step: self.step,
                len: self.data.len(),
                row,
            });
        }
        Ok(())
    }

    /// Pixels as `[r, g, b]` rows top to bottom: rgb8, bgr8, rgba8, bgra8
    /// (alpha dropped) or mono8 (grey to all three).
    pub fn rgb8(&self) -> Result<Vec<[u8; 3]>, ImageError> {
        let (bpp, order): (usize, [usize; 3]) = match self.encoding.as_str() {
            encoding::RGB8 => (3, [0, 1, 2]),
            encoding::BGR8 => (3, [2, 1, 0]),
            "rgba8" => (4, [0, 1, 2]),
            "bgra8" => (4, [2, 1, 0]),
            "mono8" => (1, [0, 0, 0]),
            _ => {
                return Err(ImageError::Encoding {
                    got: self.encoding.clone(),
                    expected: "rgb8, bgr8, rgba8, bgra8 or mono8",
                })
            }
        };
        self.rows(bpp)?;
        let mut out = Vec::with_capacity(self.width as usize * self.height as usize);
        for row in self
            .data
            .chunks(self.step as usize)
            .take(self.height as usize)
        {
            for p in row[..self.width as usize * bpp].chunks_exact(bpp) {
                out.push([p[order[0]], p[order[1]], p[order[2]]]);
            }
        }
        Ok(out)
    }

    /// Depth in metres per pixel, rows top to bottom, `NaN` where there is no
    /// depth: 16UC1 (millimetres, 0 = none) or 32FC1 (metres, 0 or non-finite
    /// = none).
    pub fn depth_m(&self) -> Result<Vec<f32>, ImageError> {
        let (bpp, mm) = match self.encoding.as_str() {
            encoding::MONO16_DEPTH => (2, true),
            encoding::DEPTH32F => (4, false),
            _ => {
                return Err(ImageError::Encoding {
                    got: self.encoding.clone(),
                    expected: "16UC1 or 32FC1",
                })
            }
        };
        self.rows(bpp)?;
        let be = self.is_bigendian != 0;
        let n = self.width as usize * self.height as usize;
        if mm && !be && self.step as usize == self.width as usize * 2 {
            // The common layout: rows without padding, little endian.
            return Ok(self.data[..n * 2]
                .chunks_exact(2)
                .map(|p| match u16::from_le_bytes([p[0], p[1]]) {
                    0 => f32::NAN,
                    d => d as f32 * 1e-3,
                })
                .collect());
        }
        let mut out = Vec::with_capacity(n);
        for row in self
            .data
            .chunks(self.step as usize)
            .take(self.height as usize)
        {
            for p in row[..self.width as usize * bpp].chunks_exact(bpp) {
                let v = if mm {
                    let b = [p[0], p[1]];
                    let d = if be {
                        u16::from_be_bytes(b)
                    } else {
                        u16::from_le_bytes(b)
                    };
                    if d == 0 {
                        f32::NAN
                    } else {
                        d as f32 * 1e-3
                    }
                } else {
                    let b = [p[0], p[1], p[2], p[3]];
                    let d = if be {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if d > 0.0 && d.is_finite() {
                        d
                    } else {
                        f32::NAN
                    }
                };
                out.push(v);
            }
        }
        Ok(out)
    }

    /// Raw 16UC1 values (millimetres, 0 = no depth), rows top to bottom.
    pub fn depth_mm(&self) -> Result<Vec<u16>, ImageError> {
        if self.encoding != encoding::MONO16_DEPTH {
            return Err(ImageError::Encoding {
                got: self.encoding.clone(),
                expected: "16UC1",
            });
        }
        self.rows(2)?;
        let be = self.is_bigendian != 0;
        let mut out = Vec::with_capacity(self.width as usize * self.height as usize);
        for row in self
            .data
            .chunks(self.step as usize)
            .take(self.height as usize)
        {
            for p in row[..self.width as usize * 2].chunks_exact(2) {
                let b = [p[0], p[1]];
                out.push(if be {
                    u16::from_be_bytes(b)
                } else {
                    u16::from_le_bytes(b)
                });
            }
        }
        Ok(out)
    }
}

impl RosMessage for Image {
    const TYPE: &'static str = "sensor_msgs/msg/Image";
    fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(self.data.len() + 64 + self.header.frame_id.len());
        self.write_cdr(&mut w);
        w.finish()
    }
}

ros_type! {
    /// sensor_msgs/CompressedImage: `format` is e.g. "jpeg" or "png".
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct CompressedImage = "sensor_msgs/CompressedImage" {
        /// Stamp and optical frame.
        pub header: Header = "std_msgs/Header header",
        /// Compression format.
        pub format: String = "string format",
        /// The compressed bytes.
        pub data: Vec<u8> = "uint8[] data",
    }
    deps ["std_msgs/Header"]
}

impl CompressedImage {
    /// Decodes to an [`Image`]: colour JPEG or PNG (`format` "jpeg", "png",
    /// "rgb8; jpeg compressed bgr8", ...) as rgb8, and
    /// compressed_depth_image_transport's "16UC1; compressedDepth png" (a
    /// 12-byte header, then a 16-bit PNG) as 16UC1, or its 32FC1 form (an
    /// inverse-depth quantised PNG, `depth = a / (v - b)`) as 32FC1.
    pub fn decode(&self) -> Result<Image, ImageError> {
        let bad = |problem: String| ImageError::Decode {
            format: self.format.clone(),
            problem,
        };
        const PNG: &[u8] = b"\x89PNG";
        let depth = self.format.contains("compressedDepth");
        let body = if depth && !self.data.starts_with(PNG) {
            self.data.get(12..).unwrap_or(&[])
        } else {
            &self.data[..]
        };
        let img = image::load_from_memory(body).map_err(|e| bad(e.to_string()))?;
        let (width, height) = (img.width(), img.height());
        if width == 0 || height == 0 {
            return Err(ImageError::Empty { width, height });
        }
        let header = self.header.clone();
        if !depth {
            let data = img.into_rgb8().into_raw();
            return Ok(Image::from_rgb8(header, width, height, data));
        }
        let raw = img.into_luma16().into_raw();
        if self.format.starts_with("32FC1") {
            let f = |k: usize| {
                self.data
                    .get(4 + 4 * k..8 + 4 * k)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .unwrap_or(f32::NAN)
            };
            let (qa, qb) = (f(0), f(1));
            let data = raw
                .iter()
                .flat_map(|&v| {
                    let d = if v == 0 {
                        f32::NAN
                    } else {
                        qa / (v as f32 - qb)
                    };
                    d.to_le_bytes()
                })
                .collect();
            return Ok(Image {
                header,
                height,
                width,
                encoding: encoding::DEPTH32F.into(),
                is_bigendian: 0,
                step: width * 4,
                data,
            });
        }
        Ok(Image {
            header,
            height,
            width,
            encoding: encoding::MONO16_DEPTH.into(),
            is_bigendian: 0,
            step: width * 2,
            data: raw.iter().flat_map(|v| v.to_le_bytes()).collect(),
        })
    }
}

impl RosMessage for CompressedImage {
    const TYPE: &'static str = "sensor_msgs/msg/CompressedImage";
}
