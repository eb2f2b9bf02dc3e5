//! Nothing the bridge receives panics it: at least 10,000 malformed
//! messages (random bytes, valid messages cut short or with bytes flipped,
//! well-formed messages with wrong sizes, encodings, NaN depth, bad
//! transforms, unknown frames) go through the same decoders the bridge
//! uses; each must come back as a value or an error, and a value must be
//! consistent (one pixel per width x height).

use gpomcp_ros::decode::{decode_color, decode_depth, decode_rgbd, intrinsics};
use gpomcp_ros::msgs::{
    CameraInfo, Header, Image, MoveBaseActionResult, Quaternion, RemoveObjectActionResult,
    TFMessage, Time, Transform, TransformStamped, Vector3, from_wire, to_wire,
};
use gpomcp_ros::tf::TfBuffer;
use proptest::prelude::*;

const CASES: u32 = 2_600; // x 4 properties = 10,400 messages

fn cfg() -> ProptestConfig {
    ProptestConfig {
        cases: CASES,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn image(w: u32, h: u32, enc: &str, bpp: u32) -> Image {
    Image {
        header: Header::default(),
        height: h,
        width: w,
        encoding: enc.into(),
        is_bigendian: 0,
        step: w * bpp,
        data: vec![7; (w * h * bpp) as usize],
    }
}

fn decode_any(bytes: &[u8]) -> usize {
    let mut ok = 0;
    if let Ok(img) = from_wire::<Image>(bytes) {
        ok += 1;
        if let Ok(c) = decode_color(&img) {
            assert_eq!(c.len(), (img.width * img.height) as usize);
        }
        if let Ok(d) = decode_depth(&img) {
            assert_eq!(d.len(), (img.width * img.height) as usize);
            assert!(d.iter().all(|v| v.is_finite() && *v >= 0.0));
        }
    }
    if let Ok(info) = from_wire::<CameraInfo>(bytes) {
        ok += 1;
        if let Ok(i) = intrinsics(&info, 0.35, 4.5) {
            assert!(i.fx > 0.0 && i.fy > 0.0);
        }
    }
    if let Ok(tf) = from_wire::<TFMessage>(bytes) {
        ok += 1;
        let mut b = TfBuffer::new();
        for t in &tf.transforms {
            let _ = b.insert(t, false);
        }
        let _ = b.lookup_f32(
            "map",
            "head_camera_rgb_optical_frame",
            Some(Time::default()),
        );
    }
    ok += from_wire::<MoveBaseActionResult>(bytes).is_ok() as usize;
    ok += from_wire::<RemoveObjectActionResult>(bytes).is_ok() as usize;
    ok
}

proptest! {
    #![proptest_config(cfg())]

    /// Random bodies behind a correct length field (what the transport delivers).
    #[test]
    fn random_bytes(body in proptest::collection::vec(any::<u8>(), 0..600)) {
        let mut bytes = (body.len() as u32).to_le_bytes().to_vec();
        bytes.extend_from_slice(&body);
        decode_any(&bytes);
        // and with a forged length field
        let mut forged = bytes.clone();
        forged[..4].copy_from_slice(&u32::MAX.to_le_bytes());
        prop_assert!(from_wire::<Image>(&forged).is_err());
    }

    /// Valid images cut short or with bytes flipped.
    #[test]
    fn mutated_images(w in 1u32..12, h in 1u32..9, pick in 0usize..4, cut in any::<prop::sample::Index>(),
                      flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..6)) {
        let (enc, bpp) = [("rgb8", 3), ("32FC1", 4), ("16UC1", 2), ("bgra8", 4)][pick];
        let mut bytes = to_wire(&image(w, h, enc, bpp)).unwrap();
        for (i, v) in &flips {
            let i = i.index(bytes.len());
            bytes[i] ^= v;
        }
        let n = cut.index(bytes.len() + 1);
        let mut cut_bytes = bytes[..n].to_vec();
        if cut_bytes.len() >= 4 {
            let l = (cut_bytes.len() - 4) as u32;
            cut_bytes[..4].copy_from_slice(&l.to_le_bytes());
        }
        decode_any(&bytes);
        decode_any(&cut_bytes);
    }

    /// Well-formed messages with wrong fields: sizes, steps, encodings,
    /// endianness flags, NaN / infinite / negative depth, odd camera_info.
    #[test]
    fn wrong_fields(w in 0u32..10_000, h in 0u32..10_000, step in any::<u32>(), len in 0usize..400,
                    enc in prop::sample::select(vec!["rgb8", "bgr8", "rgba8", "bgra8", "32FC1", "16UC1", "mono16", "8UC1", "", "32fc1"]),
                    big in any::<u8>(), depth in prop::sample::select(vec![f32::NAN, f32::INFINITY, -1.0, 0.0, 1e38, 1.5]),
                    k in proptest::collection::vec(prop::sample::select(vec![f64::NAN, 0.0, -3.0, 1e300, 300.0, 160.0]), 9)) {
        let mut data = Vec::with_capacity(len);
        while data.len() + 4 <= len {
            data.extend_from_slice(&depth.to_le_bytes());
        }
        let img = Image { header: Header::default(), height: h, width: w, encoding: enc.into(), is_bigendian: big, step, data };
        let c = decode_color(&img);
        let d = decode_depth(&img);
        if let Ok(d) = &d {
            prop_assert_eq!(d.len(), (w * h) as usize);
            prop_assert!(d.iter().all(|v| v.is_finite() && *v >= 0.0));
        }
        if let Ok(c) = &c {
            prop_assert_eq!(c.len(), (w * h) as usize);
        }
        let mut info = CameraInfo { width: w, height: h, ..CameraInfo::default() };
        info.k.copy_from_slice(&k);
        if let Ok(i) = intrinsics(&info, 0.35, 4.5) {
            prop_assert!(i.fx.is_finite() && i.fx > 0.0);
            let _ = decode_rgbd(&img, &img, &i, nalgebra::Isometry3::identity());
        }
    }

    /// Transforms with NaN, huge or denormalised values, empty, repeated or
    /// looping frame names, and lookups of frames nobody published.
    #[test]
    fn bad_transforms(links in proptest::collection::vec(
        (prop::sample::select(vec!["map", "odom", "base_link", "", "/map", "head_camera_rgb_optical_frame", "x"]),
         prop::sample::select(vec!["odom", "base_link", "torso_lift_link", "head_camera_rgb_optical_frame", "map", ""]),
         prop::sample::select(vec![0.0, 1.0, f64::NAN, f64::INFINITY, 1e9, -2.5]),
         prop::sample::select(vec![[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], [f64::NAN, 0.0, 0.0, 1.0], [0.0, 0.0, std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::FRAC_1_SQRT_2]]),
         0u32..5, any::<bool>()), 0..12),
        at in proptest::option::of(0u32..6)) {
        let mut b = TfBuffer::new();
        for (p, c, x, q, s, st) in &links {
            let t = TransformStamped {
                header: Header { seq: 0, stamp: Time { secs: *s, nsecs: 0 }, frame_id: (*p).into() },
                child_frame_id: (*c).into(),
                transform: Transform {
                    translation: Vector3 { x: *x, y: 0.0, z: 0.0 },
                    rotation: Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] },
                },
            };
            let _ = b.insert(&t, *st);
        }
        let at = at.map(|s| Time { secs: s, nsecs: 0 });
        for (target, source) in [("map", "head_camera_rgb_optical_frame"), ("map", "base_link"), ("odom", "nowhere")] {
            if let Ok(p) = b.lookup_f32(target, source, at) {
                prop_assert!(p.translation.vector.iter().all(|v| v.is_finite()));
            }
            if let Ok([x, y, yaw]) = b.planar(target, source, at) {
                prop_assert!(x.is_finite() && y.is_finite() && yaw.is_finite());
            }
        }
    }
}
