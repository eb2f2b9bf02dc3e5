//! `sensor_msgs/Image` and `sensor_msgs/CameraInfo` to and from the world
//! crate's RGB-D frame. Decoding checks everything a driver, a remapping
//! mistake or a corrupt message can get wrong (encoding, size, step, NaN)
//! and says what, since a frame that is silently wrong would poison the
//! fused point cloud for the rest of the episode.

use world::{Intrinsics, RgbdFrame};

use crate::msgs::{CameraInfo, Header, Image, RegionOfInterest};

/// Largest image side accepted (a 4K camera is 3840).
pub const MAX_SIDE: u32 = 8192;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("{topic}: encoding {encoding:?} is not supported (expected {expected})")]
    Encoding {
        topic: &'static str,
        encoding: String,
        expected: &'static str,
    },
    #[error("{topic}: {what}")]
    Size { topic: &'static str, what: String },
    #[error("camera_info: {0}")]
    CameraInfo(String),
    #[error("colour and depth frames differ: {0}")]
    Mismatch(String),
}

/// Checks dimensions and returns the bytes per pixel the step allows.
fn check_layout(img: &Image, topic: &'static str, bpp: usize) -> Result<(), DecodeError> {
    let size = |what: String| DecodeError::Size { topic, what };
    if img.width == 0 || img.height == 0 || img.width > MAX_SIDE || img.height > MAX_SIDE {
        return Err(size(format!(
            "{}x{} pixels (each side must be in 1..={MAX_SIDE})",
            img.width, img.height
        )));
    }
    let row = img.width as usize * bpp;
    if (img.step as usize) < row {
        return Err(size(format!(
            "step {} is shorter than a row of {} pixels x {bpp} bytes = {row}",
            img.step, img.width
        )));
    }
    let need = img.step as usize * img.height as usize;
    if img.data.len() != need {
        return Err(size(format!(
            "{} data bytes, but step {} x height {} = {need}",
            img.data.len(),
            img.step,
            img.height
        )));
    }
    Ok(())
}

/// Colour pixels, row-major, from `rgb8`, `bgr8`, `rgba8` or `bgra8`.
pub fn decode_color(img: &Image) -> Result<Vec<[u8; 3]>, DecodeError> {
    const TOPIC: &str = "rgb image";
    let (bpp, order): (usize, [usize; 3]) = match img.encoding.as_str() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        _ => {
            return Err(DecodeError::Encoding {
                topic: TOPIC,
                encoding: img.encoding.clone(),
                expected: "rgb8, bgr8, rgba8 or bgra8",
            });
        }
    };
    check_layout(img, TOPIC, bpp)?;
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    let mut out = Vec::with_capacity(w * h);
    for r in 0..h {
        let row = &img.data[r * step..r * step + w * bpp];
        out.extend(
            row.chunks_exact(bpp)
                .map(|p| [p[order[0]], p[order[1]], p[order[2]]]),
        );
    }
    Ok(out)
}

/// Depth in metres, row-major, `0.0` for no return: from `32FC1` (metres;
/// NaN, infinite and non-positive values are no return, as the ROS depth
/// convention has it) or `16UC1` (millimetres; 0 is no return).
pub fn decode_depth(img: &Image) -> Result<Vec<f32>, DecodeError> {
    const TOPIC: &str = "depth image";
    let big = match img.is_bigendian {
        0 => false,
        1 => true,
        v => {
            return Err(DecodeError::Size {
                topic: TOPIC,
                what: format!("is_bigendian is {v} (must be 0 or 1)"),
            });
        }
    };
    let bpp = match img.encoding.as_str() {
        "32FC1" => 4,
        "16UC1" | "mono16" => 2,
        _ => {
            return Err(DecodeError::Encoding {
                topic: TOPIC,
                encoding: img.encoding.clone(),
                expected: "32FC1 (metres) or 16UC1 (millimetres)",
            });
        }
    };
    check_layout(img, TOPIC, bpp)?;
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    let mut out = Vec::with_capacity(w * h);
    for r in 0..h {
        let row = &img.data[r * step..r * step + w * bpp];
        if bpp == 4 {
            out.extend(row.chunks_exact(4).map(|p| {
                let b = [p[0], p[1], p[2], p[3]];
                let d = if big {
                    f32::from_be_bytes(b)
                } else {
                    f32::from_le_bytes(b)
                };
                if d.is_finite() && d > 0.0 { d } else { 0.0 }
            }));
        } else {
            out.extend(row.chunks_exact(2).map(|p| {
                let b = [p[0], p[1]];
                let mm = if big {
                    u16::from_be_bytes(b)
                } else {
                    u16::from_le_bytes(b)
                };
                mm as f32 * 1e-3
            }));
        }
    }
    Ok(out)
}

/// Pinhole intrinsics from a camera_info; `near` and `far` are the
/// camera's valid depth range, which camera_info does not carry.
pub fn intrinsics(info: &CameraInfo, near: f32, far: f32) -> Result<Intrinsics, DecodeError> {
    let bad = |s: String| DecodeError::CameraInfo(s);
    if info.width == 0 || info.height == 0 || info.width > MAX_SIDE || info.height > MAX_SIDE {
        return Err(bad(format!("{}x{} pixels", info.width, info.height)));
    }
    let k = info.k;
    if k.iter().any(|v| !v.is_finite()) {
        return Err(bad(format!("non-finite K {k:?}")));
    }
    let (fx, fy, cx, cy) = (k[0], k[4], k[2], k[5]);
    if fx <= 0.0 || fy <= 0.0 || fx > 1e6 || fy > 1e6 {
        return Err(bad(format!(
            "focal lengths fx {fx}, fy {fy} must be in (0, 1e6]"
        )));
    }
    if cx.abs() > 1e6 || cy.abs() > 1e6 {
        return Err(bad(format!("principal point ({cx}, {cy}) out of range")));
    }
    if info.d.iter().any(|d| !d.is_finite() || d.abs() > 1e-9) {
        return Err(bad(format!(
            "distortion {:?}: the bridge needs a rectified image (use image_rect / depth_registered)",
            info.d
        )));
    }
    Ok(Intrinsics {
        width: info.width,
        height: info.height,
        fx: fx as f32,
        fy: fy as f32,
        cx: cx as f32,
        cy: cy as f32,
        near,
        far,
    })
}

/// One RGB-D frame from a colour image, a depth image and the camera's
/// intrinsics, at the camera pose the robot believes.
pub fn decode_rgbd(
    rgb: &Image,
    depth: &Image,
    intr: &Intrinsics,
    camera_pose: nalgebra::Isometry3<f32>,
) -> Result<RgbdFrame, DecodeError> {
    for (what, img) in [("colour", rgb), ("depth", depth)] {
        if img.width != intr.width || img.height != intr.height {
            return Err(DecodeError::Mismatch(format!(
                "{what} image is {}x{}, camera_info says {}x{}",
                img.width, img.height, intr.width, intr.height
            )));
        }
    }
    let color = decode_color(rgb)?;
    let depth = decode_depth(depth)?;
    Ok(RgbdFrame {
        intrinsics: *intr,
        color,
        depth,
        camera_pose,
    })
}

/// The `rgb8` image of a frame's colour.
pub fn encode_color(f: &RgbdFrame, header: Header) -> Image {
    let w = f.intrinsics.width;
    Image {
        header,
        height: f.intrinsics.height,
        width: w,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: w * 3,
        data: f.color.iter().flatten().copied().collect(),
    }
}

/// The `32FC1` image of a frame's depth; no return is NaN, as the ROS
/// depth convention (and openni2 on a Fetch) has it.
pub fn encode_depth(f: &RgbdFrame, header: Header) -> Image {
    let w = f.intrinsics.width;
    let mut data = Vec::with_capacity(f.depth.len() * 4);
    for &d in &f.depth {
        let v = if d > 0.0 { d } else { f32::NAN };
        data.extend_from_slice(&v.to_le_bytes());
    }
    Image {
        header,
        height: f.intrinsics.height,
        width: w,
        encoding: "32FC1".into(),
        is_bigendian: 0,
        step: w * 4,
        data,
    }
}

/// The `16UC1` (millimetre) image of a frame's depth, as some drivers send it.
pub fn encode_depth_mm(f: &RgbdFrame, header: Header) -> Image {
    let w = f.intrinsics.width;
    let mut data = Vec::with_capacity(f.depth.len() * 2);
    for &d in &f.depth {
        let mm = (d * 1000.0).round().clamp(0.0, u16::MAX as f32) as u16;
        data.extend_from_slice(&mm.to_le_bytes());
    }
    Image {
        header,
        height: f.intrinsics.height,
        width: w,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: w * 2,
        data,
    }
}

/// The camera_info of an ideal pinhole camera.
pub fn encode_info(intr: &Intrinsics, header: Header) -> CameraInfo {
    let (fx, fy, cx, cy) = (
        intr.fx as f64,
        intr.fy as f64,
        intr.cx as f64,
        intr.cy as f64,
    );
    CameraInfo {
        header,
        height: intr.height,
        width: intr.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    fn frame() -> RgbdFrame {
        let intr = Intrinsics::from_hfov(4, 3, 1.0, 0.35, 4.5);
        RgbdFrame {
            intrinsics: intr,
            color: (0..12)
                .map(|i| [i as u8, 2 * i as u8, 3 * i as u8])
                .collect(),
            depth: (0..12)
                .map(|i| {
                    if i % 5 == 0 {
                        0.0
                    } else {
                        0.5 + i as f32 * 0.25
                    }
                })
                .collect(),
            camera_pose: Isometry3::identity(),
        }
    }

    #[test]
    fn frames_round_trip_exactly() {
        let f = frame();
        let h = Header::default();
        let info = encode_info(&f.intrinsics, h.clone());
        let intr = intrinsics(&info, 0.35, 4.5).unwrap();
        assert_eq!(intr, f.intrinsics);
        let back = decode_rgbd(
            &encode_color(&f, h.clone()),
            &encode_depth(&f, h.clone()),
            &intr,
            f.camera_pose,
        )
        .unwrap();
        assert_eq!(back.color, f.color);
        assert_eq!(back.depth, f.depth);
        let mm = decode_depth(&encode_depth_mm(&f, h)).unwrap();
        for (a, b) in mm.iter().zip(&f.depth) {
            assert!((a - b).abs() <= 0.0005, "{a} vs {b}");
        }
    }

    #[test]
    fn bad_images_are_named_errors() {
        let f = frame();
        let h = Header::default();
        let mut d = encode_depth(&f, h.clone());
        d.encoding = "8UC1".into();
        let e = decode_depth(&d).unwrap_err();
        assert!(e.to_string().contains("encoding \"8UC1\""), "{e}");
        let mut d = encode_depth(&f, h.clone());
        d.data.pop();
        let e = decode_depth(&d).unwrap_err();
        assert!(
            e.to_string()
                .contains("47 data bytes, but step 16 x height 3 = 48"),
            "{e}"
        );
        let mut c = encode_color(&f, h.clone());
        c.step = 2;
        assert!(
            decode_color(&c)
                .unwrap_err()
                .to_string()
                .contains("step 2 is shorter")
        );
        // NaN and negative depth are no return, never a panic
        let mut d = encode_depth(&f, h.clone());
        d.data[4..8].copy_from_slice(&(-1.0f32).to_le_bytes());
        d.data[8..12].copy_from_slice(&f32::INFINITY.to_le_bytes());
        let v = decode_depth(&d).unwrap();
        assert_eq!((v[0], v[1], v[2]), (0.0, 0.0, 0.0));
        // size differing from camera_info
        let intr = Intrinsics::from_hfov(8, 6, 1.0, 0.35, 4.5);
        let e = decode_rgbd(
            &encode_color(&f, h.clone()),
            &encode_depth(&f, h.clone()),
            &intr,
            f.camera_pose,
        )
        .unwrap_err();
        assert!(e.to_string().contains("camera_info says 8x6"), "{e}");
        let mut info = encode_info(&f.intrinsics, h);
        info.k[0] = f64::NAN;
        assert!(intrinsics(&info, 0.3, 4.0).is_err());
    }
}
