//! Pictures: a top-down drawing of a scene that other crates extend with their
//! own layers (detected objects coloured by belief, the guess-grid heat map),
//! and PNGs of rendered colour and depth images.

use crate::camera::RgbdFrame;
use crate::geometry::OBox;
use crate::scene::Scene;
use crate::view::View;
use nalgebra::Point3;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::sync::Once;

/// DejaVu Sans Mono (Bitstream Vera licence, see `assets/DejaVu-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSansMono.ttf");
static FONT_ONCE: Once = Once::new();
const FONT_NAME: &str = "dejavu-mono";

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    #[error("cannot draw: {0}")]
    Draw(String),
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: image::ImageError,
    },
}

fn font(size: f64) -> TextStyle<'static> {
    FONT_ONCE.call_once(|| {
        // A failure leaves text undrawn; the drawing itself still works.
        let _ = plotters::style::register_font(FONT_NAME, FontStyle::Normal, FONT);
    });
    (FONT_NAME, size).into_font().color(&BLACK)
}

/// A stable colour for an object class.
pub fn class_color(class: &str) -> [u8; 3] {
    let h = class
        .bytes()
        .fold(2166136261u32, |a, b| (a ^ b as u32).wrapping_mul(16777619));
    let hue = (h % 360) as f64 / 360.0;
    let c = HSLColor(hue, 0.65, 0.45).to_rgba();
    [c.0, c.1, c.2]
}

/// A pixel position `(column, row)`.
type Px = (i32, i32);
/// A closed outline in pixels.
type Outline = Vec<Px>;

/// A top-down canvas over a scene's room: world metres -> pixels, y up.
pub struct TopDown {
    width: u32,
    height: u32,
    px_per_m: f32,
    min: [f32; 2],
    max: [f32; 2],
    max_y: f32,
    margin: f32,
    buf: Vec<u8>,
}

impl TopDown {
    /// A white canvas with a 0.3 m margin around the room; `px_per_m` clamped to [10, 1000].
    pub fn new(scene: &Scene, px_per_m: f32) -> TopDown {
        let s = if px_per_m.is_finite() {
            px_per_m.clamp(10.0, 1000.0)
        } else {
            100.0
        };
        let margin = 0.3;
        let r = &scene.room;
        let width = ((r.max.x - r.min.x + 2.0 * margin) * s).ceil() as u32;
        let height = ((r.max.y - r.min.y + 2.0 * margin) * s).ceil() as u32;
        TopDown {
            width,
            height,
            px_per_m: s,
            min: [r.min.x, r.min.y],
            max: [r.max.x, r.max.y],
            max_y: r.max.y,
            margin,
            buf: vec![255; (width * height * 3) as usize],
        }
    }

    /// Image size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Row-major RGB bytes.
    pub fn rgb(&self) -> &[u8] {
        &self.buf
    }

    /// World (x, y) to pixel coordinates.
    pub fn to_px(&self, x: f32, y: f32) -> (i32, i32) {
        (
            ((x - self.min[0] + self.margin) * self.px_per_m) as i32,
            ((self.max_y - y + self.margin) * self.px_per_m) as i32,
        )
    }

    fn with_area(
        &mut self,
        f: impl FnOnce(&DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Result<(), String>,
    ) -> Result<(), PictureError> {
        let (w, h) = (self.width, self.height);
        let area = BitMapBackend::with_buffer(&mut self.buf, (w, h)).into_drawing_area();
        f(&area).map_err(PictureError::Draw)?;
        area.present()
            .map_err(|e| PictureError::Draw(e.to_string()))
    }

    fn poly(&self, b: &OBox) -> Vec<(i32, i32)> {
        b.footprint()
            .iter()
            .map(|p| self.to_px(p[0], p[1]))
            .collect()
    }

    /// Room outline, furniture, support surfaces, objects (coloured by class, the
    /// target ringed in red), waypoints with their indices and headings.
    pub fn draw_scene(&mut self, scene: &Scene) -> Result<(), PictureError> {
        self.draw_room(scene)?;
        self.draw_furniture(scene)?;
        self.draw_waypoints(scene)?;
        self.draw_objects(scene)
    }

    /// The floor and the walls.
    fn draw_room(&mut self, scene: &Scene) -> Result<(), PictureError> {
        let room = [
            self.to_px(scene.room.min.x, scene.room.min.y),
            self.to_px(scene.room.max.x, scene.room.min.y),
            self.to_px(scene.room.max.x, scene.room.max.y),
            self.to_px(scene.room.min.x, scene.room.max.y),
        ];
        self.with_area(|a| {
            let e = |e: DrawingAreaErrorKind<_>| e.to_string();
            a.draw(&Polygon::new(
                room.to_vec(),
                RGBColor(245, 242, 235).filled(),
            ))
            .map_err(e)?;
            let mut closed = room.to_vec();
            closed.push(room[0]);
            a.draw(&PathElement::new(closed, BLACK.stroke_width(3)))
                .map_err(e)?;
            Ok(())
        })
    }

    /// Each piece's hull, named, and the outlines of the support surfaces.
    fn draw_furniture(&mut self, scene: &Scene) -> Result<(), PictureError> {
        let furn: Vec<(Outline, String, Px)> = scene
            .furniture
            .iter()
            .map(|f| {
                let hull = f.hull();
                let c = self.to_px(hull.center.x, hull.center.y);
                (self.poly(&hull), f.name.clone(), c)
            })
            .collect();
        let boards: Vec<Outline> = scene
            .surfaces
            .iter()
            .map(|s| {
                let b = OBox::new(
                    Point3::new(s.center_xy.x, s.center_xy.y, s.z),
                    s.yaw,
                    nalgebra::Vector3::new(2.0 * s.half_xy.x, 2.0 * s.half_xy.y, 0.01),
                );
                self.poly(&b)
            })
            .collect();
        let fs = (0.16 * self.px_per_m as f64).max(10.0);
        self.with_area(|a| {
            let e = |e: DrawingAreaErrorKind<_>| e.to_string();
            for (p, name, c) in &furn {
                a.draw(&Polygon::new(p.clone(), RGBColor(200, 175, 140).filled()))
                    .map_err(e)?;
                let mut q = p.clone();
                q.push(p[0]);
                a.draw(&PathElement::new(q, RGBColor(110, 80, 50).stroke_width(2)))
                    .map_err(e)?;
                a.draw(&Text::new(
                    name.clone(),
                    (
                        c.0 - (name.len() as f64 * fs * 0.3) as i32,
                        c.1 + (fs * 0.9) as i32,
                    ),
                    font(fs),
                ))
                .map_err(e)?;
            }
            for p in &boards {
                let mut q = p.clone();
                q.push(p[0]);
                a.draw(&PathElement::new(q, RGBColor(150, 120, 90).stroke_width(1)))
                    .map_err(e)?;
            }
            Ok(())
        })
    }

    /// Each waypoint as a circle with its heading and index.
    fn draw_waypoints(&mut self, scene: &Scene) -> Result<(), PictureError> {
        let wps: Vec<(Px, Px)> = scene
            .robot
            .waypoints
            .iter()
            .map(|w| {
                (
                    self.to_px(w.x, w.y),
                    self.to_px(w.x + 0.3 * w.yaw.cos(), w.y + 0.3 * w.yaw.sin()),
                )
            })
            .collect();
        let r = (0.25 * self.px_per_m) as i32;
        let fs = (0.16 * self.px_per_m as f64).max(10.0);
        self.with_area(|a| {
            let e = |e: DrawingAreaErrorKind<_>| e.to_string();
            for (i, (c, h)) in wps.iter().enumerate() {
                a.draw(&Circle::new(*c, r, RGBColor(60, 90, 200).stroke_width(2)))
                    .map_err(e)?;
                a.draw(&PathElement::new(
                    vec![*c, *h],
                    RGBColor(60, 90, 200).stroke_width(3),
                ))
                .map_err(e)?;
                a.draw(&Text::new(
                    format!("W{i}"),
                    (c.0 - r / 2, c.1 - r / 2),
                    font(fs).color(&RGBColor(30, 50, 160)),
                ))
                .map_err(e)?;
            }
            Ok(())
        })
    }

    /// The objects coloured by class; the target ringed in red.
    fn draw_objects(&mut self, scene: &Scene) -> Result<(), PictureError> {
        for o in &scene.objects {
            let c = class_color(&o.class);
            self.draw_box(&o.obox, c, None)?;
            if o.is_target {
                let p = self.to_px(o.obox.center.x, o.obox.center.y);
                let rr = (o.obox.half.xy().norm() * self.px_per_m) as i32 + 6;
                self.with_area(|a| {
                    a.draw(&Circle::new(p, rr, RED.stroke_width(3)))
                        .map_err(|e| e.to_string())
                })?;
            }
        }
        Ok(())
    }

    /// A filled box footprint with a dark outline and an optional label beside it.
    pub fn draw_box(
        &mut self,
        b: &OBox,
        rgb: [u8; 3],
        label: Option<&str>,
    ) -> Result<(), PictureError> {
        let p = self.poly(b);
        let c = self.to_px(b.center.x + b.half.x.max(b.half.y), b.center.y);
        let fs = (0.12 * self.px_per_m as f64).max(9.0);
        self.with_area(|a| {
            let e = |e: DrawingAreaErrorKind<_>| e.to_string();
            a.draw(&Polygon::new(
                p.clone(),
                RGBColor(rgb[0], rgb[1], rgb[2]).filled(),
            ))
            .map_err(e)?;
            let mut q = p.clone();
            q.push(p[0]);
            a.draw(&PathElement::new(q, BLACK.stroke_width(1)))
                .map_err(e)?;
            if let Some(l) = label {
                a.draw(&Text::new(
                    l.to_string(),
                    (c.0 + 3, c.1 - (fs / 2.0) as i32),
                    font(fs),
                ))
                .map_err(e)?;
            }
            Ok(())
        })
    }

    /// The view's frustum footprint: rays to the image corners, cut at the floor, the walls and `far`.
    pub fn draw_frustum(&mut self, view: &View, rgb: [u8; 3]) -> Result<(), PictureError> {
        let o = view.origin;
        let corners = view.far_corners();
        let pts: Vec<(i32, i32)> = corners
            .iter()
            .map(|c| {
                let d = [c.x - o[0], c.y - o[1], c.z - o[2]];
                let mut t: f32 = if d[2] < 0.0 {
                    (-o[2] / d[2]).min(1.0)
                } else {
                    1.0
                };
                // Stop at the walls too.
                for k in 0..2 {
                    if d[k] > 1e-6 {
                        t = t.min((self.max[k] - o[k]) / d[k]);
                    } else if d[k] < -1e-6 {
                        t = t.min((self.min[k] - o[k]) / d[k]);
                    }
                }
                let t = t.max(0.0);
                self.to_px(o[0] + t * d[0], o[1] + t * d[1])
            })
            .collect();
        let op = self.to_px(o[0], o[1]);
        let col = RGBColor(rgb[0], rgb[1], rgb[2]);
        self.with_area(|a| {
            let e = |e: DrawingAreaErrorKind<_>| e.to_string();
            let mut fan = vec![op];
            fan.extend(pts.iter().copied());
            a.draw(&Polygon::new(fan, col.mix(0.15).filled()))
                .map_err(e)?;
            for p in &pts {
                a.draw(&PathElement::new(vec![op, *p], col.stroke_width(2)))
                    .map_err(e)?;
            }
            let mut q = pts.clone();
            q.push(pts[0]);
            a.draw(&PathElement::new(q, col.stroke_width(1))).map_err(e)
        })
    }

    /// A heat map: each `(point, value in [0, 1])` as a square of `cell` m, blue (0) to red (1), half transparent.
    pub fn draw_heat(
        &mut self,
        cells: &[(Point3<f32>, f32)],
        cell: f32,
    ) -> Result<(), PictureError> {
        let half = cell.max(0.001) / 2.0;
        let rects: Vec<(Px, Px, RGBColor)> = cells
            .iter()
            .filter(|(p, v)| p.x.is_finite() && p.y.is_finite() && v.is_finite())
            .map(|(p, v)| {
                let v = v.clamp(0.0, 1.0) as f64;
                let c = HSLColor((1.0 - v) * 0.66, 0.9, 0.5).to_rgba();
                (
                    self.to_px(p.x - half, p.y + half),
                    self.to_px(p.x + half, p.y - half),
                    RGBColor(c.0, c.1, c.2),
                )
            })
            .collect();
        self.with_area(|a| {
            for (tl, br, c) in rects {
                a.draw(&Rectangle::new([tl, br], c.mix(0.6).filled()))
                    .map_err(|e| e.to_string())?;
            }
            Ok(())
        })
    }

    /// Text at a world position.
    pub fn draw_text(
        &mut self,
        x: f32,
        y: f32,
        text: &str,
        size_px: f64,
    ) -> Result<(), PictureError> {
        let p = self.to_px(x, y);
        self.with_area(|a| {
            a.draw(&Text::new(text.to_string(), p, font(size_px)))
                .map_err(|e| e.to_string())
        })
    }

    pub fn save_png(&self, path: impl AsRef<std::path::Path>) -> Result<(), PictureError> {
        save_rgb(path.as_ref(), &self.buf, self.width, self.height)
    }
}

fn save_rgb(path: &std::path::Path, buf: &[u8], w: u32, h: u32) -> Result<(), PictureError> {
    image::save_buffer(path, buf, w, h, image::ColorType::Rgb8).map_err(|source| {
        PictureError::Write {
            path: path.display().to_string(),
            source,
        }
    })
}

/// The frame's colour image as a PNG.
pub fn save_color_png(
    frame: &RgbdFrame,
    path: impl AsRef<std::path::Path>,
) -> Result<(), PictureError> {
    let buf: Vec<u8> = frame.color.iter().flat_map(|c| c.iter().copied()).collect();
    save_rgb(
        path.as_ref(),
        &buf,
        frame.intrinsics.width,
        frame.intrinsics.height,
    )
}

/// The frame's depth as a PNG: near (the sensor's `near`) bright yellow to far dark blue, no return black.
pub fn save_depth_png(
    frame: &RgbdFrame,
    path: impl AsRef<std::path::Path>,
) -> Result<(), PictureError> {
    let (n, f) = (
        frame.intrinsics.near,
        frame.intrinsics.far.max(frame.intrinsics.near + 1e-3),
    );
    let buf: Vec<u8> = frame
        .depth
        .iter()
        .flat_map(|&z| {
            if z <= 0.0 || !z.is_finite() {
                [0, 0, 0]
            } else {
                let t = ((z - n) / (f - n)).clamp(0.0, 1.0) as f64;
                let c = HSLColor(0.16 + 0.5 * t, 0.9, 0.6 - 0.4 * t).to_rgba();
                [c.0, c.1, c.2]
            }
        })
        .collect();
    save_rgb(
        path.as_ref(),
        &buf,
        frame.intrinsics.width,
        frame.intrinsics.height,
    )
}
