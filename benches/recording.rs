//! Criterion benchmarks of the `sim-record` hot steps at 640x480 on a real
//! YCB mesh (16k faces, 1 m in front of the camera): depth rendering, the
//! depth sensor model, the colour image, a whole frame, and the CDR
//! encoding and decoding of the images, the decoding of compressed images
//! as realsense-ros publishes them (JPEG colour, compressedDepth PNG) and
//! the undistortion remap of an Azure Kinect-like lens
//! (`RAYON_NUM_THREADS` to change the thread count).
use std::path::PathBuf;

use aerograsp::mesh::{self, Units};
use aerograsp::perception::cloud::CameraInfo;
use aerograsp::perception::undistort::Undistorter;
use aerograsp::recording::msgs::{CompressedImage, Header, Image, RosMessage};
use aerograsp::sim::motion::ObjectTrajectory;
use aerograsp::sim::{render, sensor, Scene};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::Isometry3;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("datasets")
        .join(name)
}

fn bench(c: &mut Criterion) {
    let Ok((m, _)) = mesh::load(&data("ycb_019_pitcher_base.stl"), Units::Metres) else {
        return;
    };
    let scene = Scene::new(
        m,
        ObjectTrajectory::Static(Isometry3::translation(1.10, 0.0, 1.45)),
    );
    let intr = scene.intrinsics;
    let camera_from_object = scene.camera_from_object(0.0);
    let vertices = render::vertices_in_camera(&scene.mesh, &camera_from_object);
    let r = render::render_depth_vertices(&vertices, &scene.mesh.faces, &intr, 0.05, false);
    let normals = sensor::face_normals_in_camera(&vertices, &scene.mesh.faces);

    let mut g = c.benchmark_group("sim_640x480_pitcher_1m");
    g.sample_size(20);
    g.bench_function("render_depth", |b| {
        b.iter(|| render::render_depth(&scene.mesh, &camera_from_object, &intr, 0.05).covered())
    });
    g.bench_function("render_depth_cull_back_faces", |b| {
        b.iter(|| {
            render::render_depth_vertices(&vertices, &scene.mesh.faces, &intr, 0.05, true).covered()
        })
    });
    g.bench_function("depth_sensor_model", |b| {
        b.iter(|| sensor::depth_image_mm(&r, &normals, &intr, &scene.noise, 1, 2).len())
    });
    let rot = scene.world_from_camera(0.0).rotation;
    g.bench_function("color_image", |b| {
        b.iter(|| sensor::color_image(&r, &normals, &intr, &rot, &scene.shading, None, 1, 2).len())
    });
    g.bench_function("whole_frame", |b| {
        b.iter(|| scene.frame(0.0, 3).depth_pixels)
    });
    g.finish();

    let f = scene.frame(0.0, 0);
    let header = Header::new(1, "camera");
    let color = Image::from_rgb8(header.clone(), 640, 480, f.rgb.clone());
    let depth = Image::from_depth_mm(header.clone(), 640, 480, &f.depth_mm);
    let color_cdr = color.encode();
    let depth_cdr = depth.encode();
    let mut g = c.benchmark_group("cdr_image_640x480");
    g.sample_size(30);
    g.throughput(Throughput::Bytes(color_cdr.len() as u64));
    g.bench_function("encode_rgb8", |b| b.iter(|| color.encode().len()));
    g.bench_function("decode_rgb8", |b| {
        b.iter(|| Image::decode(&color_cdr).map(|i| i.data.len()))
    });
    g.throughput(Throughput::Bytes(depth_cdr.len() as u64));
    g.bench_function("from_depth_mm_and_encode_16uc1", |b| {
        b.iter(|| {
            Image::from_depth_mm(header.clone(), 640, 480, &f.depth_mm)
                .encode()
                .len()
        })
    });
    g.bench_function("decode_16uc1_to_metres", |b| {
        b.iter(|| Image::decode(&depth_cdr).map(|i| i.depth_m().map(|d| d.len())))
    });
    g.finish();

    // Compressed as image_transport publishes them: JPEG (quality 90) and
    // compressedDepth (12-byte header, 16-bit PNG), CDR decode included.
    let encode = |img: image::DynamicImage, fmt: image::ImageFormat| {
        let mut out = Vec::new();
        match fmt {
            image::ImageFormat::Jpeg => {
                let mut e = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90);
                e.encode_image(&img).map(|_| ()).ok();
            }
            _ => {
                img.write_to(&mut std::io::Cursor::new(&mut out), fmt).ok();
            }
        }
        out
    };
    let Some(rgb) = image::RgbImage::from_raw(640, 480, f.rgb.clone()) else {
        return;
    };
    let Some(l16) =
        image::ImageBuffer::<image::Luma<u16>, _>::from_raw(640, 480, f.depth_mm.clone())
    else {
        return;
    };
    let jpeg = CompressedImage {
        header: header.clone(),
        format: "rgb8; jpeg compressed bgr8".into(),
        data: encode(rgb.into(), image::ImageFormat::Jpeg),
    }
    .encode();
    let mut depth_data = vec![0u8; 12];
    depth_data.extend(encode(l16.into(), image::ImageFormat::Png));
    let png_depth = CompressedImage {
        header: header.clone(),
        format: "16UC1; compressedDepth png".into(),
        data: depth_data,
    }
    .encode();
    let mut g = c.benchmark_group("compressed_640x480");
    g.sample_size(30);
    g.bench_function("decode_jpeg_colour", |b| {
        b.iter(|| {
            <CompressedImage as RosMessage>::decode(&jpeg).map(|m| m.decode().map(|i| i.data.len()))
        })
    });
    g.bench_function("decode_compressed_depth_png", |b| {
        b.iter(|| {
            <CompressedImage as RosMessage>::decode(&png_depth)
                .map(|m| m.decode().map(|i| i.depth_mm().map(|d| d.len())))
        })
    });
    g.bench_function("decode_both", |b| {
        b.iter(|| {
            let c = <CompressedImage as RosMessage>::decode(&jpeg)
                .map(|m| m.decode().map(|i| i.data.len()));
            let d = <CompressedImage as RosMessage>::decode(&png_depth)
                .map(|m| m.decode().map(|i| i.depth_mm().map(|d| d.len())));
            (c.is_ok(), d.is_ok())
        })
    });
    // The Azure Kinect-like rational lens of tests/real_recordings.rs.
    let mut cam = CameraInfo::pinhole(640, 480, 615.0, 615.0, 319.5, 239.5);
    cam.distortion = [0.45, -2.5, 0.0006, -0.0004, 1.4, 0.33, -2.3, 1.33];
    g.bench_function("undistorter_build", |b| {
        b.iter(|| Undistorter::new(&cam).map(|u| u.camera().width))
    });
    if let Some(u) = Undistorter::new(&cam) {
        g.bench_function("undistort_depth_and_colour", |b| {
            b.iter(|| {
                (
                    u.depth(&f.depth_mm, 0).map(|d| d.len()),
                    u.rgb(&f.rgb).map(|c| c.len()),
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
